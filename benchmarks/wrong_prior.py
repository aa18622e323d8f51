"""The benchmarks with a wrong physical model as prior: the table and figure of docs/results.md.

::

    python benchmarks/wrong_prior.py --out out/prior              # runs every case (about an hour of CPU)
    python benchmarks/wrong_prior.py --out out/prior --cases dp03_s03 lorenz_s03
    python benchmarks/wrong_prior.py --from out/prior             # the table and figure from saved reports

Each case is one ``solcasadi sweep SYSTEM --prior-spread S --json`` (the command is printed
beside its row); its report is saved as ``CASE.json`` in ``--out``, and a folder of such
reports is read back with ``--from``.  The figure, ``wrong_prior.png`` in the same folder,
draws the regulated share of each controller per case
(:func:`solcasadi.plots.plot_prior_sweeps`).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys

_DP02 = ["--system-set", "initial_low=[0,-0.2,-0.2,0,0,0]", "--system-set", "initial_high=[0,0.2,0.2,0,0,0]"]
_DP03 = ["--system-set", "initial_low=[0,-0.3,-0.3,0,0,0]", "--system-set", "initial_high=[0,0.3,0.3,0,0,0]"]
FIRST_SEED = 6000
#: (key, label, sweep arguments after SYSTEM)
CASES = (
    ("dp02_s03", "double pendulum ±0.2 rad, ±30 %", ["double_pendulum", "--seeds", "40", "--episodes", "5",
                                                    "--prior-spread", "0.3", *_DP02]),
    ("dp03_s03", "double pendulum ±0.3 rad, ±30 %", ["double_pendulum", "--seeds", "40", "--episodes", "5",
                                                    "--prior-spread", "0.3", *_DP03]),
    ("dp03_s05", "double pendulum ±0.3 rad, ±50 %", ["double_pendulum", "--seeds", "40", "--episodes", "5",
                                                    "--prior-spread", "0.5", *_DP03]),
    ("cp_s03", "cartpole swing-up, ±30 %", ["cartpole", "--seeds", "40", "--episodes", "1", "--prior-spread", "0.3"]),
    ("lorenz_s03", "Lorenz, ±30 %", ["lorenz", "--seeds", "20", "--prior-spread", "0.3"]),
    ("lorenz_s05", "Lorenz, ±50 %", ["lorenz", "--seeds", "20", "--prior-spread", "0.5"]),
    ("pend_s03", "pendulum, ±30 %", ["pendulum", "--seeds", "20", "--prior-spread", "0.3"]),
)


def command(args: list[str], first_seed: int = FIRST_SEED, workers: int | None = None) -> list[str]:
    """The ``solcasadi sweep`` command line of one case."""
    extra = ["--first-seed", str(first_seed), "--json"] + ([] if workers is None else ["--workers", str(workers)])
    return ["solcasadi", "sweep", *args, *extra]


def run_case(key: str, args: list[str], out: str, first_seed: int, workers: int | None) -> dict:
    """Run one case's sweep in a subprocess (the installed solcasadi) and save its report."""
    cmd = command(args, first_seed, workers)
    argv = [sys.executable, "-c", "import sys; from solcasadi.cli import main; sys.exit(main(sys.argv[1:]))", *cmd[1:]]
    res = subprocess.run(argv, check=True, capture_output=True, text=True)
    rep = json.loads(res.stdout)
    with open(os.path.join(out, f"{key}.json"), "w") as f:
        json.dump(rep, f)
    return rep


def table(cases: list[tuple[str, str, dict]]) -> str:
    """The Markdown table of docs/results.md from (key, label, report) triples."""
    from solcasadi.plots import _single_episode      # the figure's test of a one-episode sweep
    lines = ["| case | SOL + prior, first episode | SOL + prior, all episodes | SOL without prior (first) "
             "| LQR on the prior | LQR on the truth |", "|---|---|---|---|---|---|"]
    for _, label, r in cases:
        n = r["seeds"]
        many = not _single_episode(r)
        allep = f"{r['regulated']}/{n}" if many else "–"
        bare = f"{r['no_prior_regulated']}/{n}" + (f" ({r['no_prior_first_episode_regulated']})" if many else "")
        lines.append(f"| {label} | {r['first_episode_regulated']}/{n} | {allep} | {bare} | "
                     f"{r['lqr_prior_regulated']}/{n} | {r['lqr_regulated']}/{n} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", help="run the cases and save their reports and the figure here")
    where.add_argument("--from", dest="source", help="read the cases' reports (CASE.json) from this folder")
    ap.add_argument("--cases", nargs="*", choices=[k for k, _, _ in CASES], help="a subset of the cases")
    ap.add_argument("--first-seed", type=int, default=FIRST_SEED, help=f"first seed (default {FIRST_SEED})")
    ap.add_argument("--workers", type=int, help="processes per sweep (default: every core)")
    a = ap.parse_args(argv)
    from solcasadi.plots import plot_prior_sweeps

    folder = a.out or a.source
    keys = a.cases or [k for k, _, _ in CASES]
    done = []
    for key, label, args in CASES:
        if key not in keys:
            continue
        print(f"{key}: {shlex.join(command(args, a.first_seed, a.workers))}", flush=True)
        if a.out:
            os.makedirs(a.out, exist_ok=True)
            rep = run_case(key, args, a.out, a.first_seed, a.workers)
        else:
            path = os.path.join(a.source, f"{key}.json")
            if not os.path.exists(path):
                print(f"  no {path}; skipped")
                continue
            with open(path) as f:
                rep = json.load(f)
        done.append((key, label, rep))
    if not done:
        print("no reports to show", file=sys.stderr)
        return 1
    print(table(done))
    png = plot_prior_sweeps([(label, rep) for _, label, rep in done], os.path.join(folder, "wrong_prior.png"),
                            title="Regulated with a wrong physical model as prior")
    print(png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
