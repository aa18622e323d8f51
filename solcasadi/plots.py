"""The paper's figures: states and control; V(t), the components of P(t), the prediction error;
and the regulated shares of sweeps with a wrong prior (:func:`plot_prior_sweeps`).

Every function saves a PNG and returns its path; matplotlib runs headless (Agg).
What every figure shows, so that it reads without the code:

- states and inputs are named with their units (from the
  :class:`~solcasadi.systems.System`, carried on the trajectory by the runners;
  ``x1``, ``x2``, ... otherwise);
- the samples whose input carried exploration are shaded;
- side-by-side panels share their y-scales, so the runs compare by eye;
- a run that stopped before its end (it left the domain D or diverged) says so
  in its title, and its cost is marked as not comparable.
"""

from __future__ import annotations

import os
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .exceptions import ParameterError  # noqa: E402
from .simulate import Trajectory  # noqa: E402

__all__ = ["plot_states_control", "plot_comparison", "plot_learning", "plot_run", "plot_prior_sweeps"]

#: The P components drawn in colour with a legend (the largest by peak |P_ij|); the rest are grey.
P_LABELLED = 6
_EXPLORE_STYLE = dict(color="tab:orange", alpha=0.12, lw=0)
_TITLE_WIDTH = 60          # characters per title line before it wraps


def _labels(traj: Trajectory, state_labels=None, input_labels=None):
    n, m = traj.x.shape[1], traj.u.shape[1]
    xs = state_labels or traj.info.get("state_labels") or [f"x{i + 1}" for i in range(n)]
    us = input_labels or traj.info.get("input_labels") or (["u"] if m == 1 else [f"u{j + 1}" for j in range(m)])
    return list(xs), list(us)


def _shade_exploration(ax, traj: Trajectory, label: bool = False) -> None:
    """Shade the time spans in which the applied input carried exploration."""
    if traj.exploring is None or not traj.exploring.any():
        return
    on = np.r_[False, traj.exploring, False]
    starts = np.flatnonzero(on[1:] & ~on[:-1])
    ends = np.flatnonzero(~on[1:] & on[:-1])
    for i, (a, b) in enumerate(zip(starts, ends)):
        ax.axvspan(traj.t[a], traj.t[b], label="exploration" if (label and i == 0) else None, **_EXPLORE_STYLE)


def _stop_note(traj: Trajectory) -> str:
    if traj.stop == "timeout":
        return ""
    what = "left the domain" if traj.stop == "domain" else "diverged"
    return f" — {what} at t = {traj.t[-1]:.2f} s"


def _title(text: str) -> str:
    return "\n".join(textwrap.wrap(text, _TITLE_WIDTH)) if text else ""


def _state_axes(ax_x, ax_u, traj: Trajectory, title: str, state_labels=None, input_labels=None):
    xs, us = _labels(traj, state_labels, input_labels)
    for i in range(traj.x.shape[1]):
        ax_x.plot(traj.t, traj.x[:, i], label=xs[i])
    _shade_exploration(ax_x, traj, label=True)
    _shade_exploration(ax_u, traj)
    ax_x.set_title(_title(title + _stop_note(traj)), fontsize=10)
    ax_x.set_ylabel("state")
    ax_x.grid(True, alpha=0.3)
    ax_x.legend(loc="upper right", fontsize=8)
    for j in range(traj.u.shape[1]):
        ax_u.step(traj.t[:-1], traj.u[:, j], where="post", label=us[j])
    ax_u.set_xlabel("t [s]")
    ax_u.set_ylabel("input" if len(us) > 1 else us[0])
    if len(us) > 1:
        ax_u.legend(loc="upper right", fontsize=8)
    ax_u.grid(True, alpha=0.3)


def plot_states_control(traj: Trajectory, path: str, title: str = "", state_names=None,
                        input_names=None) -> str:
    """States (top) and control (bottom) of one run.

    ``state_names``/``input_names`` override the labels the trajectory carries.
    """
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, layout="constrained")
    _state_axes(a, b, traj, title, state_names, input_names)
    return _save(fig, path)


def plot_comparison(trajs: dict[str, Trajectory], path: str, title: str = "", costs=None) -> str:
    """Runs side by side, one column each (the paper's Fig. pend/pend1: (a) LQR, (b) SOL).

    The columns share their y-scales (states with states, inputs with inputs).
    ``costs`` maps a column's label to its J; None marks a cost that is not
    comparable (its run was not regulated), shown as "J n/c", and a run that
    stopped early shows its J as truncated and not comparable.
    """
    k = len(trajs)
    fig, axes = plt.subplots(2, k, figsize=(4.5 * k, 5.2), sharex=True, sharey="row", squeeze=False,
                             layout="constrained")
    labelled = next((tr for tr in trajs.values() if tr.info.get("state_labels")), None)
    xs, us = _labels(labelled) if labelled is not None else (None, None)
    for c, (label, tr) in enumerate(trajs.items()):
        t = f"({chr(97 + c)}) {label}"
        if costs and label in costs:
            if costs[label] is None:
                t += "  J n/c"
            elif tr.stop == "timeout":
                t += f"  J = {costs[label]:.3f}"
            else:
                t += f"  J = {costs[label]:.3f} (truncated, n/c)"
        _state_axes(axes[0, c], axes[1, c], tr, t, xs, us)
    if title:
        fig.suptitle(_title(title))
    return _save(fig, path)


def _basis_pair_names(traj: Trajectory, p: int):
    names = traj.info.get("basis_names")
    if names is None or len(names) != p:
        names = [f"φ{i + 1}" for i in range(p)]
    return names


def plot_learning(traj: Trajectory, path: str, title: str = "") -> str:
    """The value V(t), the components of P(t), and the prediction error ‖ẋ − ΞΘ‖ (the paper's ``*_vpe`` figures).

    Of the p(p+1)/2 components of P, the :data:`P_LABELLED` largest (by peak
    |P_ij| over the run) are drawn in colour and named by their pair of bases
    (``P[x1, sin(x1)]``, from ``traj.info['basis_names']`` where the runners
    set it); the others are thin grey lines.  Exploration is shaded.
    """
    if traj.P is None:
        raise ValueError("plot_learning needs a trajectory recorded from a SOLController (P, V, errors)")
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True, layout="constrained")
    a.plot(traj.t, traj.V)
    a.set_ylabel("V")
    a.grid(True, alpha=0.3)
    if title:
        a.set_title(_title(title + _stop_note(traj)), fontsize=10)
    p = traj.P.shape[1]
    iu = np.triu_indices(p)
    comp = traj.P[:, iu[0], iu[1]]
    order = np.argsort(-np.nanmax(np.abs(comp), axis=0))
    top, rest = order[:P_LABELLED], order[P_LABELLED:]
    if rest.size:
        b.plot(traj.t, comp[:, rest], color="0.7", lw=0.5)
        b.plot([], [], color="0.7", lw=0.5, label=f"{rest.size} other components")
    names = _basis_pair_names(traj, p)
    for i in top:
        b.plot(traj.t, comp[:, i], lw=1.0, label=f"P[{names[iu[0][i]]}, {names[iu[1][i]]}]")
    b.set_ylabel("components of P")
    b.grid(True, alpha=0.3)
    b.legend(loc="upper left", fontsize=7, ncol=2)
    c.semilogy(traj.t, np.maximum(traj.pred_error, 1e-16))
    c.set_ylabel("prediction error ‖ẋ − ΞΘ‖")
    c.set_xlabel("t [s]")
    c.grid(True, alpha=0.3)
    for ax in (a, b, c):
        _shade_exploration(ax, traj, label=ax is a)
    if traj.exploring is not None and traj.exploring.any():
        a.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def plot_run(traj: Trajectory, outdir: str, name: str, title: str = "", state_names=None) -> list[str]:
    """The paper's two figures of one benchmark run: ``{name}_states.png`` (states and control)
    and, when the run recorded P, ``{name}_vpe.png`` (V(t), components of P(t), prediction error)."""
    paths = [plot_states_control(traj, os.path.join(outdir, f"{name}_states.png"), title, state_names)]
    if traj.P is not None:
        paths.append(plot_learning(traj, os.path.join(outdir, f"{name}_vpe.png"),
                                   f"{title}: V, P, prediction error" if title else ""))
    return paths


#: The bars of :func:`plot_prior_sweeps`: (label, field of a sweep's report, colour).
_PRIOR_BARS = (("SOL + prior, first episode", "first_episode_regulated", "tab:blue"),
               ("SOL + prior, all episodes", "regulated", "tab:cyan"),
               ("SOL without the prior", "no_prior_regulated", "tab:gray"),
               ("LQR on the prior", "lqr_prior_regulated", "tab:orange"),
               ("LQR on the truth", "lqr_regulated", "tab:green"))


def plot_prior_sweeps(cases: list[tuple[str, dict]], path: str, title: str = "") -> str:
    """Regulated share per controller for sweeps with a wrong prior, one group of bars per case.

    Parameters
    ----------
    cases : list of (label, report)
        ``report`` a :func:`solcasadi.runs.sweep` result with ``prior_spread``
        (``solcasadi sweep SYSTEM --prior-spread S --json``).  A single-episode
        sweep (every run used one episode) draws no "all episodes" bar: it
        equals the first episode's.
    path : str
        Where the PNG goes.
    """
    for label, rep in cases:
        if "lqr_prior_regulated" not in rep:
            raise ParameterError(f"cases: {label!r} is not a sweep with a wrong prior (its report has no "
                                 "lqr_prior_regulated); run it with --prior-spread")
    fig, ax = plt.subplots(figsize=(10.0, 1.0 + 0.9 * len(cases)))
    width = 0.8 / len(_PRIOR_BARS)
    for b, (name, key, colour) in enumerate(_PRIOR_BARS):
        for c, (label, rep) in enumerate(cases):
            if rep.get(key) is None or (key == "regulated" and _single_episode(rep)):
                continue
            y = c + (b - (len(_PRIOR_BARS) - 1) / 2) * width
            share = rep[key] / rep["seeds"]
            ax.barh(y, share, height=width, color=colour, label=name)
            ax.text(share + 0.01, y, f"{rep[key]}/{rep['seeds']}", va="center", fontsize=7)
    ax.set_yticks(range(len(cases)), [textwrap.fill(label, 22) for label, _ in cases])
    ax.invert_yaxis()
    ax.set_xlim(0, 1.12)
    ax.set_xlabel("share of seeds regulated")
    handles, labels = ax.get_legend_handles_labels()
    seen = dict(zip(labels, handles))
    ax.legend([seen[n] for n, _, _ in _PRIOR_BARS if n in seen], [n for n, _, _ in _PRIOR_BARS if n in seen],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    if title:
        ax.set_title(_title(title))
    fig.tight_layout()
    return _save(fig, path)


def _single_episode(rep: dict) -> bool:
    """Whether every run of a sweep used one episode."""
    return all(r.get("episodes_used", 1) <= 1 for r in rep.get("runs", []))


def _save(fig, path: str) -> str:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
