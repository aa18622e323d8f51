"""Cartpole: does a learnt model make the swing-up reliable?  One episode, then second episodes from it.

    PYTHONPATH=. python tools/tuning/cartpole_second_episode.py --seeds 40 --first-seed 0 --out second.jsonl

Per seed: the first 30 s episode with the cartpole's settings, then three second episodes
from the same x₀, each from a copy of the controller as the first left it
(:func:`solcasadi.io.save` / :func:`solcasadi.io.load`):

* ``learn``: the benchmark's episode rule (database and model kept, P reset to P₀, learning on);
* ``frozen``: the same with identification off (the model of the first episode, P from P₀);
* ``keepP``: database, model and P kept, learning on.

One JSON line per seed (``--out``, appended: whether each episode regulated and its final
angle) and the counts at the end.  ``--set KEY=VALUE`` changes the settings as
``solcasadi run --set`` does; ``--u-bound B`` sets the plant's input bounds to ±B N.
"""

import argparse
import json
import os
import tempfile

from solcasadi import io
from solcasadi.robustness import with_input_bound
from solcasadi.runs import run_learning, trajectory_summary
from solcasadi.settings import parse_assignment
from solcasadi.simulate import simulate
from solcasadi.systems.cartpole import system

VARIANTS = ("learn", "frozen", "keepP")


def second_episode(sysm, path, x0, variant):
    """A second episode from the controller saved at ``path``: its summary."""
    ctrl = io.load(path)
    ctrl.reset_episode(reset_P=variant != "keepP")
    ctrl.learning = variant != "frozen"
    tr = simulate(sysm.plant(), ctrl, x0, sysm.duration, h=ctrl.settings.h, domain=sysm.domain)
    return trajectory_summary(sysm, tr)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--u-bound", type=float, help="the plant's input bounds ±B N (default: the system's)")
    ap.add_argument("--out")
    a = ap.parse_args()
    sysm = system()
    if a.u_bound is not None:
        sysm = with_input_bound(sysm, a.u_bound)
    settings = sysm.settings.with_(**dict(parse_assignment(kv) for kv in a.set))
    counts = dict.fromkeys(("first",) + VARIANTS, 0)
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            res, ctrl, _ = run_learning(sysm, None, seed, episodes=1, settings=settings)
            path = io.save(ctrl, os.path.join(tmp, f"seed{seed}.npz"))
            row = {"seed": seed, "first": res["regulated"], "first_x1": res["final_state"][0]}
            for v in VARIANTS:
                sm = second_episode(sysm, path, res["x0"], v)
                row[v], row[v + "_x1"] = sm["regulated"], float(sm["final_state"][0])
            for k in counts:
                counts[k] += bool(row[k])
            print(json.dumps(row), flush=True)
            if a.out:
                with open(a.out, "a") as f:
                    f.write(json.dumps(row) + "\n")
    print(" ".join(f"{k} {v}/{a.seeds}" for k, v in counts.items()))


if __name__ == "__main__":
    main()
