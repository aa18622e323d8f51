"""Success rate of the generated C closed loop from seeded starts, beside Python's.

    PYTHONPATH=. python benchmarks/c_sweep.py cartpole --seeds 20 --real float --python sweep.json
    PYTHONPATH=. python benchmarks/c_sweep.py examples/systems/coupled_pendulums.py:system --seeds 10 --real double

For each seed k the sources are generated with the exploration of seed k
(``render_system(system, seed=k)``; only ``NAME_sol.*`` and ``main.c`` change, so
only they are recompiled) and the example runs ``-q --seed k --episodes E``: the
x0 that ``System.sample_x0(k)`` draws, up to the system's E episodes, stopping
at the first regulated one, as ``runs.run_learning``.  SYSTEM is a benchmark name or
``FILE.py:NAME``, as on the command line.  The build is portable
(``make REAL=... ARCH=``: no -march=native).  ``--python FILE`` reads a
``solcasadi sweep NAME --json`` output of the same seeds and sets its outcome
per seed beside the C's.  Prints a table and, with ``--json``, one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

from solcasadi.codegen import render_system
from solcasadi.systems import load_system


def _write_changed(files: dict, d: str) -> None:
    """Write the files whose text changed (unchanged ones keep their mtime: make skips them)."""
    for name, text in files.items():
        path = os.path.join(d, name)
        if os.path.exists(path):
            with open(path, encoding="utf-8", newline="") as fh:
                if fh.read() == text:
                    continue
        with open(path, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)


def run_seed(system, seed: int, d: str, real: str, episodes: int) -> dict:
    name = system.name
    _write_changed(render_system(system, seed=seed), d)
    subprocess.run(["make", "-s", "-C", d, f"REAL={real}", "ARCH=", f"{name}_example"], check=True,
                   capture_output=True, text=True)
    r = subprocess.run([os.path.join(d, f"{name}_example"), "-q", "--seed", str(seed), "--episodes", str(episodes)],
                       check=True, capture_output=True, text=True)
    s = dict(re.findall(r"(\w+)=(\S+)", r.stderr))
    return {"seed": seed, "regulated": s["regulated"] == "1", "episodes_used": int(s["episodes"]),
            "stop": s["stop"], "cost": float(s["J"]), "fits": int(s["fits"]), "admitted": int(s["admitted"]),
            "p_resets": int(s["p_resets"]), "summary": r.stderr.strip()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("system")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--real", choices=("float", "double"), default="float")
    ap.add_argument("--episodes", type=int, default=None, help="default: the system's")
    ap.add_argument("--python", metavar="FILE", help="a `solcasadi sweep SYSTEM --json` output of the same seeds")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    sy = load_system(a.system)
    E = sy.episodes if a.episodes is None else a.episodes
    py = {}
    if a.python:
        with open(a.python) as fh:
            py = {r["seed"]: r for r in json.load(fh)["runs"]}
    rows, t0 = [], time.time()
    with tempfile.TemporaryDirectory() as d:
        for k in range(a.first_seed, a.first_seed + a.seeds):
            row = run_seed(sy, k, d, a.real, E)
            if k in py:
                row["python_regulated"] = bool(py[k]["regulated"])
                row["python_episodes_used"] = py[k]["episodes_used"]
                row["python_cost"] = py[k]["cost"]
            rows.append(row)
            if not a.json:
                p = (f"  python {'REG' if row['python_regulated'] else '---'} ep {row['python_episodes_used']}"
                     f" J {row['python_cost']:.6g}") if k in py else ""
                print(f"{k:4d} C/{a.real} {'REG' if row['regulated'] else '---'} ep {row['episodes_used']}"
                      f" J {row['cost']:.6g} stop {row['stop']}{p}", flush=True)
    n_c = sum(r["regulated"] for r in rows)
    out = {"system": a.system, "real": a.real, "seeds": a.seeds, "first_seed": a.first_seed, "episodes": E,
           "c_regulated": n_c, "wall_time": time.time() - t0, "runs": rows}
    if py:
        both = [r for r in rows if "python_regulated" in r]
        out["python_regulated"] = sum(r["python_regulated"] for r in both)
        out["same_outcome"] = sum(r["python_regulated"] == r["regulated"] for r in both)
        out["same_outcome_and_episodes"] = sum(r["python_regulated"] == r["regulated"]
                                               and r["python_episodes_used"] == r["episodes_used"] for r in both)
    if a.json:
        print(json.dumps(out))
    else:
        extra = (f"; Python (double) {out['python_regulated']}/{len(py)}, same outcome on {out['same_outcome']}"
                 if py else "")
        print(f"C {a.real}: {n_c}/{a.seeds} regulated within {E} episodes{extra} ({out['wall_time']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
