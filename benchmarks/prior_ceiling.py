"""What bounds SOL with a prior: the same starts with the model known exactly.

::

    python benchmarks/prior_ceiling.py                       # the three cases, seeds 7000-7039
    python benchmarks/prior_ceiling.py --cases dp03 --seeds 10 --first-seed 100

Per seed, one episode from the system's seeded x₀, each controller in closed loop with the
true plant:

* ``truth, learning off``: SOL on the true dynamics' projection onto the model class
  (the system's ``prior`` set to its own dynamics), identification off (``ctrl.learning =
  False``); P integrates as usual;
* ``truth linearised, learning off``: the same on the true linearisation at x_ref;
* ``truth as prior, learning``: SOL learning with the true dynamics as its prior;
* ``prior, learning off`` and ``prior, learning off, no exploration``: SOL on a wrong prior
  (:func:`solcasadi.prior.scaled_prior`, ``--spread``) with identification off, with the
  shipped exploration and with none;
* ``LQR on the truth``.

The SOL-learning rates with the wrong prior and without a prior are the sweep's
(``solcasadi sweep SYSTEM --prior-spread S --first-seed F``), run separately.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import casadi as ca
import numpy as np

#: (key, label, system, half-range of the initial link angles or None)
CASES = (("dp02", "double pendulum ±0.2 rad", "double_pendulum", 0.2),
         ("dp03", "double pendulum ±0.3 rad", "double_pendulum", 0.3),
         ("cp", "cartpole swing-up", "cartpole", None))
COLUMNS = ("truth, learning off", "truth linearised, learning off", "truth as prior, learning",
           "prior, learning off", "prior, learning off, no exploration", "LQR on the truth")


def case_system(name: str, half: float | None):
    """The benchmark, its double-pendulum links started within ±half (rad) when given."""
    from solcasadi.systems import get_system
    s = get_system(name)
    if half is not None:
        box = np.array([0.0, half, half, 0.0, 0.0, 0.0])
        s = dataclasses.replace(s, initial_low=-box, initial_high=box)
    return s


def linearised(system):
    """The true dynamics' linearisation at x_ref, as a callable model."""
    from solcasadi.lqr import linearize
    A, B = linearize(system.f(), np.asarray(system.x_ref, float))
    xr = ca.DM(system.x_ref)
    return lambda x, u: ca.mtimes(ca.DM(A), x - xr) + ca.mtimes(ca.DM(B), u)


def one_seed(system, seed: int, spread: float) -> dict:
    """Whether each of :data:`COLUMNS` regulates from the seed's x₀ (one episode)."""
    from solcasadi.prior import scaled_prior
    from solcasadi.runs import run_closed_loop, trajectory_summary
    prior, _ = scaled_prior(system, seed, spread)
    x0 = system.sample_x0(seed)
    truth = system.dynamics
    quiet = system.settings.with_(**{"exploration.amplitude": 0.0})
    runs = {COLUMNS[0]: (truth, False, None), COLUMNS[1]: (linearised(system), False, None),
            COLUMNS[2]: (truth, True, None), COLUMNS[3]: (prior, False, None), COLUMNS[4]: (prior, False, quiet)}
    controllers = {}
    for col, (model, learn, settings) in runs.items():
        controllers[col] = dataclasses.replace(system, prior=model).controller(seed, settings=settings)
        controllers[col].learning = learn
    controllers[COLUMNS[5]] = system.lqr()
    return {col: bool(trajectory_summary(system, run_closed_loop(system, ctrl, x0))["regulated"])
            for col, ctrl in controllers.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="*", choices=[k for k, *_ in CASES], help="a subset of the cases")
    ap.add_argument("--seeds", type=int, default=40, help="number of seeds (default 40)")
    ap.add_argument("--first-seed", type=int, default=7000, help="first seed (default 7000)")
    ap.add_argument("--spread", type=float, default=0.3, help="the wrong prior's spread (default 0.3)")
    ap.add_argument("-v", "--verbose", action="store_true", help="print every seed")
    a = ap.parse_args(argv)
    print("| case | " + " | ".join(COLUMNS) + " |\n|---|" + "---|" * len(COLUMNS), flush=True)
    for key, label, name, half in CASES:
        if a.cases and key not in a.cases:
            continue
        system = case_system(name, half)
        tally = dict.fromkeys(COLUMNS, 0)
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            row = one_seed(system, seed, a.spread)
            if a.verbose:
                print(f"  {key} {seed}: " + " ".join(str(int(row[c])) for c in COLUMNS), file=sys.stderr, flush=True)
            for c in COLUMNS:
                tally[c] += row[c]
        print(f"| {label} | " + " | ".join(f"{tally[c]}/{a.seeds}" for c in COLUMNS) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
