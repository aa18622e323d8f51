"""Success rate of SOL and LQR on the double inverted pendulum against the initial angle range.

    PYTHONPATH=. python tools/tuning/double_pendulum_sweep.py --ranges 0.05 0.1 0.2 0.3 --seeds 20 --json out.json
    PYTHONPATH=. python tools/tuning/double_pendulum_sweep.py --ranges 0.1 --set explore_fmin=0.5 explore_fmax=10.0

Each seed draws θ₁, θ₂ uniformly in ±range (q and the rates 0) and drives the
exploration; SOL runs up to the system's episodes (20 s each), LQR (python-control
on the true linearisation, same |u| bound, same plant and cost) runs once.
``--set key=value ...`` runs with ``SETTINGS.with_(...)`` (:func:`parse_set`, which
tools/tuning/double_pendulum_tune.py uses too), for checking a lever chosen on the tuning seeds.
``--u-bound B`` sets the plant's input bounds to ±B N, for SOL and LQR alike.
``--extra-bases sin`` (or ``cubic``, ``angle_cubic``, ``centrifugal``, ``cross``: :data:`EXTRA_BASES`)
adds sin θ₁, sin θ₂ (or θ₁³, θ₂³; the four cubics in θ₁, θ₂; θ₁θ̇₁², θ₂θ̇₁², θ₁θ̇₂², θ₂θ̇₂²; θ₁θ₂)
to Φ, for SOL only; the value function gets them too.
"""

import argparse
import dataclasses
import json

import numpy as np
from tqdm.auto import tqdm

from solcasadi.robustness import with_input_bound
from solcasadi.runs import run_learning, trajectory_summary
from solcasadi.settings import parse_assignment
from solcasadi.simulate import simulate
from solcasadi import bases as B
from solcasadi.systems.double_pendulum import SETTINGS, make_bases, system


#: ``--extra-bases``: bases added to the system's Φ = {1, x, x²} (x = [q, θ₁, θ₂, q̇, θ̇₁, θ̇₂]).
#: All but ``cross`` are odd, so the odd model class puts them in the drift; ``cross`` (θ₁θ₂,
#: the second-order term of cos(θ₁ − θ₂) in the mass matrix) is even and goes to the input gain.
EXTRA_BASES = {
    "sin": lambda: B.sin(6, which=[1, 2]),
    "cubic": lambda: B.power(6, 3, which=[1, 2]),
    "angle_cubic": lambda: B.monomial(6, (0, 3, 0, 0, 0, 0), (0, 0, 3, 0, 0, 0), (0, 2, 1, 0, 0, 0), (0, 1, 2, 0, 0, 0)),
    "centrifugal": lambda: B.monomial(6, (0, 1, 0, 0, 2, 0), (0, 0, 1, 0, 2, 0), (0, 1, 0, 0, 0, 2), (0, 0, 1, 0, 0, 2)),
    "cross": lambda: B.monomial(6, (0, 1, 1, 0, 0, 0)),
}


def with_extra_bases(s, name):
    """The system ``s`` with the bases ``EXTRA_BASES[name]`` added to its Φ (``name`` None or ``"paper"``: ``s``)."""
    if name in (None, "paper"):
        return s
    extra = EXTRA_BASES[name]
    return dataclasses.replace(s, make_bases=lambda: make_bases() + extra())


def parse_set(pairs):
    """``["key=value", ...]`` → dict, each read as the command line's ``--set`` reads it."""
    return dict(parse_assignment(kv) for kv in pairs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ranges", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.3])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--episodes", type=int)
    ap.add_argument("--json")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--u-bound", type=float, help="the plant's input bounds ±B N (default: the system's)")
    ap.add_argument("--extra-bases", choices=sorted(EXTRA_BASES), help="bases added to Φ (SOL only)")
    a = ap.parse_args()
    changes = parse_set(a.set)
    settings = SETTINGS.with_(**changes)
    table = []
    for rng_ in a.ranges:
        s = system(rng_, settings)
        if a.u_bound is not None:
            s = with_input_bound(s, a.u_bound)
        s = with_extra_bases(s, a.extra_bases)
        rows = []
        for seed in tqdm(range(a.first_seed, a.first_seed + a.seeds), desc=f"±{rng_} rad", unit="seed"):
            res, _, _ = run_learning(s, None, seed, episodes=a.episodes)
            tr = simulate(s.plant(), s.lqr(), res["x0"], s.duration, h=s.settings.h, domain=s.domain)
            lq = trajectory_summary(s, tr)
            rows.append({"seed": seed, "x0": res["x0"], "regulated": res["regulated"], "cost": res["cost"],
                         "episodes_used": res["episodes_used"], "time_to_regulate": res["time_to_regulate"],
                         "peak_abs_u": res["peak_abs_u"], "lqr_regulated": lq["regulated"], "lqr_cost": lq["cost"]})
        ok = [r for r in rows if r["regulated"]]
        ratios = [r["cost"] / r["lqr_cost"] for r in ok if r["lqr_regulated"]]
        summary = {"range": rng_, "changes": changes, "extra_bases": a.extra_bases, "seeds": len(rows), "sol_regulated": len(ok),
                   "sol_regulated_1_episode": sum(r["episodes_used"] == 1 for r in ok),
                   "sol_regulated_5_episodes": sum(r["episodes_used"] <= 5 for r in ok),
                   "lqr_regulated": sum(r["lqr_regulated"] for r in rows),
                   "median_cost_ratio": float(np.median(ratios)) if ratios else None,
                   "cost_ratios": ratios,
                   "median_episodes_used": float(np.median([r["episodes_used"] for r in ok])) if ok else None,
                   "runs": rows}
        table.append(summary)
        rng_ratio = f" ({min(ratios):.2f}-{max(ratios):.2f})" if ratios else ""
        print(f"±{rng_}: SOL {len(ok)}/{len(rows)} (1 episode {summary['sol_regulated_1_episode']}, "
              f"<=5 episodes {summary['sol_regulated_5_episodes']}), LQR {summary['lqr_regulated']}/{len(rows)}, "
              f"median J_SOL/J_LQR {summary['median_cost_ratio']}{rng_ratio}", flush=True)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(table, fh, indent=1)


if __name__ == "__main__":
    main()
