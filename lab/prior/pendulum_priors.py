"""The pendulum from [3.27, 1.92] with 30 %-wrong priors: J of the learned (frozen) controller over J*.

    python lab/prior/pendulum_priors.py [--fixed] [--first-seed S] [--seeds N]

--fixed replaces the weight rule w = N0 min(1, r(Xi_d)/r(Xi0)) by w = N0 (the ablation of the residual ratio).
Prints per seed the ratio J_SOL/J* (J* = 10.746, docs/results.md) and the learned equations.
"""
import argparse

from solcasadi.identify import OnlineIdentifier
from solcasadi.runs import compare_lqr, with_wrong_prior
from solcasadi.systems import get_system

J_STAR = 10.746

ap = argparse.ArgumentParser()
ap.add_argument("--fixed", action="store_true")
ap.add_argument("--first-seed", type=int, default=0)
ap.add_argument("--seeds", type=int, default=4)
a = ap.parse_args()
if a.fixed:
    OnlineIdentifier.weight_of_prior = lambda self, *fit: float(self.prior.weight)
ratios = []
for seed in range(a.first_seed, a.first_seed + a.seeds):
    res, _ = compare_lqr(with_wrong_prior(get_system("pendulum"), seed, 0.3), [3.27, 1.92], seed)
    r = res["sol"]["cost"] / J_STAR
    ratios.append(r)
    print(seed, f"{r:.4f}", res["sol"]["regulated"], res["identified"])
print(f"J_SOL/J*: min {min(ratios):.4f} max {max(ratios):.4f}")
