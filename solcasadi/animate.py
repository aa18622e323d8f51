"""GIF animations of a run, like the paper's video (cartpole, double inverted pendulum on a cart).

Each animated system has a *geometry*: a function of the state that returns
the cart position (or None) and the polyline of the links from the pivot to
the tip.  Angles are from upright, positive towards +x, so a link of length l
at angle θ from a pivot (px, py) ends at (px + l sin θ, py + l cos θ).

Registered geometries (lengths are the paper's):

* ``pendulum``: fixed pivot, x = [θ, θ̇], l = 0.5;
* ``cartpole``: x = [θ, θ̇, q, q̇], L = 0.8;
* ``double_pendulum``: x = [q, θ₁, θ₂, q̇, θ̇₁, θ̇₂], l₁ = 1, l₂ = 2 (absolute angles,
  as the cos(θ₁ − θ₂) of the paper's mass matrix says).

Frames are subsampled to ``frames`` (default 60) so a GIF stays small and quick to write.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import PillowWriter  # noqa: E402

from .exceptions import ParameterError  # noqa: E402
from .simulate import Trajectory  # noqa: E402

__all__ = ["GEOMETRIES", "geometry", "animate"]


def _pendulum(x, l=0.5):
    return None, np.array([[0.0, 0.0], [l * np.sin(x[0]), l * np.cos(x[0])]])


def _cartpole(x, L=0.8):
    q = x[2]
    return q, np.array([[q, 0.0], [q + L * np.sin(x[0]), L * np.cos(x[0])]])


def _double_pendulum(x, l1=1.0, l2=2.0):
    q, t1, t2 = x[0], x[1], x[2]
    p1 = np.array([q + l1 * np.sin(t1), l1 * np.cos(t1)])
    p2 = p1 + [l2 * np.sin(t2), l2 * np.cos(t2)]
    return q, np.array([[q, 0.0], p1, p2])


#: system name -> (geometry function, total link length)
GEOMETRIES = {"pendulum": (_pendulum, 0.5), "cartpole": (_cartpole, 0.8),
              "double_pendulum": (_double_pendulum, 3.0)}


def geometry(name: str):
    """The (geometry, reach) of a system name; raises ParameterError for systems without one."""
    if name not in GEOMETRIES:
        raise ParameterError(f"no animation geometry for system {name!r}; known: {', '.join(GEOMETRIES)}")
    return GEOMETRIES[name]


def animate(system: str, traj: Trajectory, path: str, frames: int = 60, fps: int = 15, title: str = "") -> str:
    """Write a GIF of ``traj`` for ``system`` (a key of :data:`GEOMETRIES`); returns the path.

    Parameters
    ----------
    frames : int
        Number of frames, evenly spaced in time over the run (≥ 2).
    fps : int
        Frames per second of the GIF (the GIF runs faster than real time when
        frames/fps is shorter than the run).
    """
    geo, reach = geometry(system)
    if frames < 2:
        raise ParameterError(f"frames must be >= 2, got {frames}")
    idx = np.unique(np.linspace(0, len(traj.t) - 1, frames).round().astype(int))
    shapes = [geo(traj.x[k]) for k in idx]
    carts = [c for c, _ in shapes if c is not None]
    xs = np.concatenate([pts[:, 0] for _, pts in shapes])
    lo, hi = min(xs.min(), -reach) - 0.3 * reach, max(xs.max(), reach) + 0.3 * reach
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.set_xlim(lo, hi)
    ax.set_ylim(-1.2 * reach, 1.3 * reach)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="0.6", lw=0.8)
    (links,) = ax.plot([], [], "o-", lw=3, color="C0", ms=5)
    cart = plt.Rectangle((0, -0.05 * reach), 0.25 * reach, 0.1 * reach, color="C1") if carts else None
    if cart is not None:
        ax.add_patch(cart)
    label = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)

    def draw(i):
        c, pts = shapes[i]
        links.set_data(pts[:, 0], pts[:, 1])
        if cart is not None:
            cart.set_x(c - 0.125 * reach)
        label.set_text(f"t = {traj.t[idx[i]]:.2f} s")

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    # frame by frame into the writer: one draw per frame (FuncAnimation.save draws each twice)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, path, dpi=72):
        for i in range(len(idx)):
            draw(i)
            writer.grab_frame()
    plt.close(fig)
    return path
