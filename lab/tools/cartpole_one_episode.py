"""Cartpole swing-up in one episode: the success rate of settings variants on a range of seeds.

    PYTHONPATH=. python tools/tuning/cartpole_one_episode.py --seeds 20 --first-seed 0 \\
        --set ridge=1e-3 --set ridge=1e-3,min_samples=100 --out results.jsonl

Each ``--set`` is one variant, ``key=value[,key=value...]`` applied as
``SETTINGS.with_(...)`` to the cartpole's settings (``--set none``: the settings
as they are).  Every variant runs ``--episodes`` episodes (default 1) of
``--duration`` seconds (default 30) per seed, one process.  One line of JSON per
variant goes to ``--out`` (appended) and a one-line summary to stdout:
regulated count, the regulated seeds, and how the failures ended: ``domain``
(left D: spun past |x₁| = 3π or the cart past 10 m), ``upright_2pi`` (held at
the wrong upright x₁ ≈ ±2π), ``hanging`` (never swung up), ``timeout`` (anything
else at 30 s); and ``first_up``, the first upright the pole came within 0.5 rad of
in the last episode (``"0"``, the target; ``"far"``, the one at 2π on the side it
started; ``null``, none), counted against the end in ``first_up_end``.  Besides
the SOLSettings fields, ``--set`` takes ``anchor``, ``anchor_cos``, ``gamma``, ``hold``,
``invariant_states``, ``p0``, ``periodic`` and ``u_bound`` (:data:`SYSTEM_KEYS`).
"""

import argparse
import dataclasses
import json
import time

import numpy as np

from solcasadi.controller import SOLController
from solcasadi.robustness import with_input_bound
from solcasadi.runs import run_learning
from solcasadi.settings import parse_assignment
from solcasadi.systems.cartpole import SETTINGS, CartpoleSystem, system

#: Keys of ``--set`` that are not SOLSettings fields: ``anchor`` (a in [0, 1]: each P
#: update is (1 − a)·(the update at the current state) + a·(the same update at the
#: reference x̃ = 0), so that P also learns the target's neighbourhood), ``anchor_cos``
#: (c: the anchor acts only while cos x₁ < c, e.g. 0 while the pole is below the horizontal;
#: default: always), ``gamma`` (the system's
#: discount), ``hold`` (seconds from the controller's start during which P stays P₀
#: and the P-ODE does not run; the law then gives u = 0 plus the exploration, so
#: ``hold`` equal to ``explore_time`` lets the exploration alone drive the cart while
#: the first model forms), ``invariant_states`` (the system's, as state indices joined
#: by ``+``; ``none``: no state declared invariant, the model class before 887cd28),
#: ``u_bound`` (B: the plant's input bounds ±B newton), ``periodic`` (1: the fits also
#: leave out, in W and W₁, the bases that are not 2π-periodic in the angle x₁, i.e. x₁,
#: x₁², x₁³; the plant is 2π-periodic in x₁, so the model class then is too; the value
#: function keeps every basis), ``p0`` (c > 0: P₀ = c·Q on the block of the linear bases x₁..x₄ and 0
#: elsewhere, so that V starts as c·x̃ᵀQx̃, which ranks the target below the far uprights ±2π
#: before P has seen them; the paper's P₀ is 0).
SYSTEM_KEYS = ("anchor", "anchor_cos", "gamma", "hold", "invariant_states", "p0", "periodic", "u_bound")


def nonperiodic_bases(problem, states=(0,)):
    """Boolean mask over the bases: True where φ(x + 2π e_k) ≠ φ(x) for a k in ``states`` (at fixed random x)."""
    X = np.random.default_rng(0).uniform(-1.0, 1.0, (8, problem.n))
    F = np.array([problem.phi(x).full().ravel() for x in X])
    drop = np.zeros(problem.p, dtype=bool)
    for k in states:
        shift = 2 * np.pi * np.eye(problem.n)[k]
        Fs = np.array([problem.phi(x + shift).full().ravel() for x in X])
        drop |= np.any(np.abs(F - Fs) > 1e-9 * (1.0 + np.abs(F)), axis=0)
    return drop


class _HeldController(SOLController):
    hold = 0.0

    def _advance_P(self, xt, Xi, dt, model_changed):
        if self._t_total < self.hold:
            pr = self.problem
            return self.P0.copy(), np.asarray(pr.control(xt, self.P0, Xi)).ravel(), 0.0
        return super()._advance_P(xt, Xi, dt, model_changed)


class _AnchoredController(SOLController):
    anchor = 0.0
    anchor_cos = 2.0      # the anchor acts while cos x₁ < anchor_cos (above 1: always)

    def _advance_P(self, xt, Xi, dt, model_changed):
        if not np.cos(xt[0]) < self.anchor_cos:
            return super()._advance_P(xt, Xi, dt, model_changed)
        # both updates count in the stats (stiff updates, retries): the counters are of 2 updates per interval
        P1, _, _, rho = self._pupdate.advance(xt, self.P, Xi, dt, None if model_changed else self._rho, self.stats)
        P2, _, _, _ = self._pupdate.advance(np.zeros_like(xt), self.P, Xi, dt, None, self.stats)
        self._rho = rho
        P = (1.0 - self.anchor) * P1 + self.anchor * P2
        pr = self.problem
        return P, np.asarray(pr.control(xt, P, Xi)).ravel(), float(pr.value(xt, P))


@dataclasses.dataclass
class _Variant(CartpoleSystem):
    hold: float = 0.0
    periodic: bool = False
    anchor: float = 0.0
    anchor_cos: float = 2.0
    p0: float = 0.0

    def controller(self, seed=0, settings=None, problem=None, native=None):
        P0 = None
        if self.p0 > 0:
            problem = problem or self.problem()
            P0 = np.zeros((problem.p, problem.p))
            li = np.array(problem.linear_indices)
            P0[np.ix_(li, li)] = self.p0 * self.Q
        ctrl = super().controller(seed, settings, problem, native, P0)
        if self.periodic:
            ident, pr = ctrl.identifier, ctrl.problem
            keep = np.tile(~nonperiodic_bases(pr), 1 + pr.m)
            ident.columns = keep if ident.columns is None else ident.columns & keep
        if self.hold > 0:
            ctrl.__class__ = _HeldController
            ctrl.hold = self.hold
        if self.anchor > 0:
            ctrl.__class__ = _AnchoredController
            ctrl.anchor = self.anchor
            ctrl.anchor_cos = self.anchor_cos
        return ctrl


def variant_system(changes):
    """The cartpole with the system-level keys of ``changes`` applied; the rest returned as settings changes."""
    sys_changes = {k: changes.pop(k) for k in SYSTEM_KEYS if k in changes}
    base = system()
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    fields["hold"] = sys_changes.pop("hold", 0.0)
    fields["periodic"] = bool(sys_changes.pop("periodic", False))
    fields["anchor"] = float(sys_changes.pop("anchor", 0.0))
    fields["anchor_cos"] = float(sys_changes.pop("anchor_cos", 2.0))
    fields["p0"] = float(sys_changes.pop("p0", 0.0))
    if fields["p0"] < 0:
        raise ValueError(f"p0 must be >= 0, got {fields['p0']}")
    if fields["anchor_cos"] != 2.0 and fields["anchor"] == 0:
        raise ValueError("anchor_cos needs anchor > 0 (it says where the anchor acts)")
    if not 0.0 <= fields["anchor"] <= 1.0:
        raise ValueError(f"anchor must be in [0, 1], got {fields['anchor']}")
    if fields["anchor"] > 0 and fields["hold"] > 0:
        raise ValueError("anchor and hold cannot be combined (each replaces the P update)")
    if "invariant_states" in sys_changes:
        v = sys_changes["invariant_states"]
        sys_changes["invariant_states"] = () if v in ("", "none") else tuple(int(i) for i in str(v).split("+"))
    if "u_bound" in sys_changes:
        bounded = with_input_bound(base, sys_changes.pop("u_bound"))
        sys_changes["u_min"], sys_changes["u_max"] = bounded.u_min, bounded.u_max
    fields.update(sys_changes)
    return _Variant(**fields), changes


def parse_set(text):
    """``"key=value,key=value"`` → dict, each value read as the command line's ``--set`` reads it."""
    if text in ("", "none"):
        return {}
    return dict(parse_assignment(kv) for kv in text.split(","))


def failure(res):
    """How a run that did not regulate ended: its stop reason, or where it hovered at the end."""
    if res["stop"] != "timeout":
        return res["stop"]
    x1 = res["final_state"][0]
    if abs(abs(x1) - 2 * np.pi) < 0.5:
        return "upright_2pi"
    if abs(abs(x1) - np.pi) < 1.0:
        return "hanging"
    return "timeout"


def first_upright(x0, x1, window=0.5):
    """The first upright the angle trace ``x1`` comes within ``window`` of: "0", "far" (2π on x0's side) or None."""
    far = np.sign(x0[0]) * 2 * np.pi
    at0 = np.flatnonzero(np.abs(x1) < window)
    atf = np.flatnonzero(np.abs(x1 - far) < window)
    if not len(at0) and not len(atf):
        return None
    return "0" if not len(atf) or (len(at0) and at0[0] < atf[0]) else "far"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--set", action="append", default=None, metavar="KEY=VALUE[,KEY=VALUE]")
    ap.add_argument("--out")
    a = ap.parse_args()
    for spec in a.set or ["none"]:
        sysm, changes = variant_system(parse_set(spec))
        settings = SETTINGS.with_(**changes)
        t0 = time.perf_counter()
        rows = []
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            res, _, traj = run_learning(sysm, None, seed, episodes=a.episodes, duration=a.duration,
                                        settings=settings)
            rows.append({"seed": seed, "regulated": res["regulated"], "episodes_used": res["episodes_used"],
                         "t_reg": res["time_to_regulate"], "end": None if res["regulated"] else failure(res),
                         "first_up": first_upright(res["x0"], np.asarray(traj.x)[:, 0]),
                         "p_resets": res["controller"]["p_resets"]})
        ok = [r["seed"] for r in rows if r["regulated"]]
        ends = {}
        for r in rows:
            if r["end"]:
                ends[r["end"]] = ends.get(r["end"], 0) + 1
        first_up = {}
        for r in rows:
            key = f"{r['first_up']}->{'regulated' if r['regulated'] else r['end']}"
            first_up[key] = first_up.get(key, 0) + 1
        line = {"set": spec, "seeds": [a.first_seed, a.first_seed + a.seeds - 1], "episodes": a.episodes,
                "duration": a.duration, "regulated": len(ok), "n": len(rows), "ok": ok, "fail_ends": ends, "first_up_end": first_up,
                "wall": round(time.perf_counter() - t0, 1), "rows": rows}
        print(f"{spec:50s} {len(ok):2d}/{len(rows)}  ends={ends}  first_up={first_up}  ok={ok}  ({line['wall']} s)",
              flush=True)
        if a.out:
            with open(a.out, "a") as f:
                f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
