"""The paper's figures: states and control; V(t), the components of P(t), the prediction error.

Every function saves a PNG and returns its path; matplotlib runs headless (Agg).
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .simulate import Trajectory  # noqa: E402

__all__ = ["plot_states_control", "plot_comparison", "plot_learning", "plot_run"]


def _state_axes(ax_x, ax_u, traj: Trajectory, title: str, state_names=None):
    n = traj.x.shape[1]
    for i in range(n):
        ax_x.plot(traj.t, traj.x[:, i], label=state_names[i] if state_names else f"x{i + 1}")
    ax_x.set_title(title)
    ax_x.set_ylabel("state")
    ax_x.grid(True, alpha=0.3)
    ax_x.legend(loc="upper right", fontsize=8)
    for j in range(traj.u.shape[1]):
        ax_u.step(traj.t[:-1], traj.u[:, j], where="post", label=f"u{j + 1}" if traj.u.shape[1] > 1 else "u")
    ax_u.set_xlabel("t [s]")
    ax_u.set_ylabel("control")
    ax_u.grid(True, alpha=0.3)


def plot_states_control(traj: Trajectory, path: str, title: str = "", state_names=None) -> str:
    """States (top) and control (bottom) of one run."""
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    _state_axes(a, b, traj, title, state_names)
    return _save(fig, path)


def plot_comparison(trajs: dict[str, Trajectory], path: str, title: str = "", costs=None) -> str:
    """Runs side by side, one column each (the paper's Fig. pend/pend1: (a) LQR, (b) SOL)."""
    k = len(trajs)
    fig, axes = plt.subplots(2, k, figsize=(4.5 * k, 5), sharex=True, squeeze=False)
    for c, (label, tr) in enumerate(trajs.items()):
        t = f"({chr(97 + c)}) {label}"
        if costs and label in costs:
            t += f"  J = {costs[label]:.3f}"
        _state_axes(axes[0, c], axes[1, c], tr, t)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def plot_learning(traj: Trajectory, path: str, title: str = "") -> str:
    """The value V(t), the components of P(t), and the prediction error ‖ẋ − ΞΘ‖ (the paper's ``*_vpe`` figures)."""
    if traj.P is None:
        raise ValueError("plot_learning needs a trajectory recorded from a SOLController (P, V, errors)")
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    a.plot(traj.t, traj.V)
    a.set_ylabel("V")
    a.grid(True, alpha=0.3)
    if title:
        a.set_title(title)
    p = traj.P.shape[1]
    iu = np.triu_indices(p)
    b.plot(traj.t, traj.P[:, iu[0], iu[1]], lw=0.8)
    b.set_ylabel("components of P")
    b.grid(True, alpha=0.3)
    c.semilogy(traj.t, np.maximum(traj.pred_error, 1e-16))
    c.set_ylabel("prediction error")
    c.set_xlabel("t [s]")
    c.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_run(traj: Trajectory, outdir: str, name: str, title: str = "", state_names=None) -> list[str]:
    """The paper's two figures of one benchmark run: ``{name}_states.png`` (states and control)
    and, when the run recorded P, ``{name}_vpe.png`` (V(t), components of P(t), prediction error)."""
    paths = [plot_states_control(traj, os.path.join(outdir, f"{name}_states.png"), title, state_names)]
    if traj.P is not None:
        paths.append(plot_learning(traj, os.path.join(outdir, f"{name}_vpe.png"),
                                   f"{title}: V, P, prediction error" if title else ""))
    return paths


def _save(fig, path: str) -> str:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
