"""The ``solcasadi`` command line (its contract: docs/contract.md).

User errors (unknown system, malformed --x0, bad values) print one line
``solcasadi: error: ...`` and exit with status 2, never a traceback.

SYSTEM is a benchmark name or ``FILE.py:NAME``, a user's file that defines a
:class:`~solcasadi.System` (or a zero-argument function returning one) called
NAME; a file that cannot give its system is a user error too.  The options of
``robustness`` and ``codegen-bench`` are those of
:mod:`solcasadi.experiments.robustness` and
:mod:`solcasadi.experiments.codegen_bench` (``add_arguments``/``run``).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys

from .exceptions import SolcasadiError
from .systems import SYSTEMS
from .systems.spec import is_file_spec, split_file_spec

__all__ = ["main"]


def _finite_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{s!r} is not a finite number")
    return v


def _positive_float(s: str) -> float:
    v = _finite_float(s)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{s!r} must be > 0")
    return v


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{s!r} must be >= 1")
    return v


def _seed(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{s!r} must be >= 0")
    return v


def _system(s: str) -> str:
    """A benchmark name or FILE.py:NAME (the file is loaded when the command runs)."""
    if s in SYSTEMS:
        return s
    if is_file_spec(s):
        try:
            split_file_spec(s)
        except SolcasadiError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return s
    raise argparse.ArgumentTypeError(f"invalid choice: {s!r} (choose from {', '.join(SYSTEMS)}, or FILE.py:NAME)")


def _setting(s: str) -> tuple:
    """``FIELD=VALUE`` of ``--set`` (:func:`solcasadi.settings.parse_assignment`)."""
    from .settings import parse_assignment
    try:
        return parse_assignment(s)
    except SolcasadiError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


_SET_HELP = ("change one field of the system's SOLSettings, e.g. --set ridge=1e-3 (repeatable; "
             "the fields: docs/settings.md)")


def _add_set(parser) -> None:
    parser.add_argument("--set", type=_setting, action="append", default=[], metavar="FIELD=VALUE",
                        help=_SET_HELP)


_SYSTEM_HELP = f"a benchmark ({', '.join(SYSTEMS)}) or FILE.py:NAME, a System in a Python file"


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's error contract: one line on stderr, exit status 2 (no usage block)."""

    def error(self, message):
        self.exit(2, f"solcasadi: error: {' '.join(str(message).split())} (see solcasadi --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="solcasadi", description="Structured Online Learning control with CasADi.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", help="online learning on a benchmark or a user's system")
    r.add_argument("system", type=_system, metavar="SYSTEM", help=_SYSTEM_HELP)
    r.add_argument("--x0", type=_finite_float, nargs="+", metavar="X", help="initial state (default: drawn with --seed)")
    r.add_argument("--seed", type=_seed, default=0, help="seed of x0 and of the exploration (default 0)")
    r.add_argument("--episodes", type=_positive_int, help="learning episodes (default: the system's)")
    r.add_argument("--duration", type=_positive_float, help="seconds per episode (default: the system's)")
    r.add_argument("--exact-derivative", action="store_true", help="identify from the exact ẋ, not differences")
    r.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    _add_set(r)

    c = sub.add_parser("compare-lqr", help="SOL and LQR from the same x0 (the paper's Fig. pend/pend1)")
    c.add_argument("system", type=_system, metavar="SYSTEM", help=_SYSTEM_HELP)
    c.add_argument("--x0", type=_finite_float, nargs="+", metavar="X", help="initial state (default: drawn with --seed)")
    c.add_argument("--seed", type=_seed, default=0, help="seed of x0 and of the exploration (default 0)")
    c.add_argument("--duration", type=_positive_float)
    c.add_argument("--plot", metavar="DIR")
    c.add_argument("--json", action="store_true")
    _add_set(c)

    s = sub.add_parser("sweep", help="success rate over seeded starts")
    s.add_argument("system", type=_system, metavar="SYSTEM", help=_SYSTEM_HELP)
    s.add_argument("--seeds", type=_positive_int, default=20, help="number of seeds (default 20)")
    s.add_argument("--first-seed", type=_seed, default=0, help="first seed (default 0)")
    s.add_argument("--episodes", type=_positive_int)
    s.add_argument("--duration", type=_positive_float)
    s.add_argument("--workers", type=_positive_int, help="processes (default: every core)")
    s.add_argument("--no-lqr", action="store_true", help="skip the LQR baseline")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a dask.distributed cluster at ADDRESS (needs the dask extra)")
    s.add_argument("--json", action="store_true")
    _add_set(s)

    b = sub.add_parser("bench", help="speed of the online loop, as ratios against plain numpy")
    b.add_argument("--systems", nargs="+", choices=SYSTEMS, metavar="SYSTEM", help="default: all")
    b.add_argument("--repeat", type=_positive_int, default=30, help="timing batches per median (default 30)")
    b.add_argument("--scaling", action="store_true", help="also the P-update cost against p, beside RLS")
    b.add_argument("--sweep", action="store_true", help="also 20-seed pendulum and lorenz sweeps, 2 workers against serial")
    b.add_argument("--sampled", action="store_true",
                   help="also the sampled-data law's update cost, median and worst, in Python and in the generated C "
                        "(valgrind), on the double pendulum and InvertedDoublePendulum-v5 (needs the gym extra)")
    b.add_argument("--plot", metavar="DIR", help="write the scaling plot into DIR")
    b.add_argument("--json", action="store_true")

    g = sub.add_parser("codegen", help="embedded C of the whole online SOL step, plant and example")
    g.add_argument("system", type=_system, metavar="SYSTEM", help=_SYSTEM_HELP)
    g.add_argument("--out", metavar="DIR", help="output folder (default generated/NAME, NAME the system's name)")
    g.add_argument("--seed", type=_seed, default=0, help="seed of the exploration baked into the C (default 0)")
    _add_set(g)

    rp = sub.add_parser("reproduce", help="every Section-4 result into a directory, with summary.md")
    rp.add_argument("--out", required=True, metavar="DIR", help="output directory")
    rp.add_argument("--systems", nargs="+", choices=SYSTEMS, metavar="SYSTEM",
                    help=f"benchmarks to include (default: all of {', '.join(SYSTEMS)})")
    rp.add_argument("--seed", type=_seed, default=0, help="seed of the benchmark runs (default 0)")
    rp.add_argument("--workers", type=_positive_int, help="processes (default: min(2, cores))")
    rp.add_argument("--json", action="store_true", help="print summary.json's path and wall time as JSON")

    # their options live beside the measurements they drive
    from .experiments import codegen_bench, robustness, suggested
    suggested.add_arguments(sub.add_parser("suggested", help="success rates with the suggested settings",
                                           description=suggested.DESCRIPTION))
    robustness.add_arguments(sub.add_parser("robustness", help="noise, plant faults and actuator limits",
                                            description=robustness.DESCRIPTION))
    codegen_bench.add_arguments(sub.add_parser("codegen-bench", help="size and speed of the generated C",
                                               description=codegen_bench.DESCRIPTION))
    return p


def _cost(r: dict, d: int = 4) -> str:
    """A cost for the text output, marked n/c when it is not comparable (run not regulated)."""
    return f"{r['cost']:.{d}f}" + ("" if r.get("cost_comparable", True) else " (n/c)")


def _ratio(v, d: int = 3) -> str:
    return "n/c" if v is None else f"{v:.{d}f}"


def _print_run(res: dict) -> None:
    print(f"{res['system']} from x0 = {res['x0']} (seed {res['seed']}, ẋ: {res['derivative']})")
    reg = f"regulated at t = {res['time_to_regulate']:.2f} s" if res["regulated"] else f"NOT regulated (stop: {res['stop']})"
    print(f"  {reg}; cost J = {_cost(res)}; episodes used {res['episodes_used']}; "
          f"wall {res['wall_time']:.2f} s for {res['steps']} samples")
    print("  identified model:")
    for eq in res["identified"]:
        print(f"    {eq}")
    print(f"  {res['value_function']}")


def _load(spec, changes=()):
    """The system of SYSTEM, with the ``--set`` changes applied to a copy of its settings."""
    from .systems import load_system
    system = load_system(spec)
    if changes:
        system = copy.copy(system)
        system.settings = system.settings.with_(**dict(changes))
    return system


def _cmd_run(a) -> int:
    from .experiments.runner import run_learning
    system = _load(a.system, a.set)
    res, ctrl, traj = run_learning(system, a.x0, a.seed, a.episodes, a.duration, a.exact_derivative,
                                   progress=not a.json)
    if a.plot:
        from .plots import plot_learning, plot_states_control
        nm = system.name
        res["plots"] = [
            plot_states_control(traj, os.path.join(a.plot, f"{nm}_states.png"), f"{nm}: SOL (last episode)"),
            plot_learning(traj, os.path.join(a.plot, f"{nm}_vpe.png"), f"{nm}: V, P, prediction error"),
        ]
    if a.json:
        print(json.dumps(res))
    else:
        _print_run(res)
        for f in res.get("plots", []):
            print(f"  wrote {f}")
    return 0


def _cmd_compare(a) -> int:
    from .experiments.runner import compare_lqr
    res, trajs = compare_lqr(_load(a.system, a.set), a.x0, a.seed, a.duration, progress=not a.json)
    if a.plot:
        from .plots import plot_comparison, plot_learning
        tag = "_".join(f"{v:g}" for v in res["x0"])
        # a cost that is not comparable shows as n/c, not as a number beside the others
        costs = {label: (res[k]["cost"] if res[k]["cost_comparable"] else None) for label, k in
                 (("LQR", "lqr"), ("SOL (learned)", "sol"), ("SOL (online trial)", "sol_online"))}
        res["plots"] = [
            plot_comparison({"LQR": trajs["lqr"], "SOL (learned)": trajs["sol"]},
                            os.path.join(a.plot, f"compare_lqr_{tag}.png"), f"x0 = {res['x0']}", costs),
            plot_comparison({"SOL (online trial)": trajs["sol_online"]},
                            os.path.join(a.plot, f"online_trial_{tag}.png"), f"x0 = {res['x0']}", costs),
            plot_learning(trajs["sol_online"], os.path.join(a.plot, f"online_trial_vpe_{tag}.png"),
                          "online trial: V, P, prediction error"),
        ]
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['system']} from x0 = {res['x0']}, γ = {res['gamma']}")
    for key, label in (("lqr", "LQR"), ("sol", "SOL (learned)"), ("sol_online", "SOL (online trial)")):
        r = res[key]
        t = f"{r['time_to_regulate']:.2f} s" if r["regulated"] else "not regulated"
        print(f"  {label:<19} J = {_cost(r):>8}   {t}")
    ratios = (res["cost_ratio_vs_lqr"], res["online_cost_ratio_vs_lqr"])
    print(f"  J_SOL/J_LQR = {_ratio(ratios[0])} (learned), {_ratio(ratios[1])} (online trial)"
          + ("; n/c: a run not regulated, whose cost is not comparable" if None in ratios else ""))
    print("  identified model:")
    for eq in res["identified"]:
        print(f"    {eq}")
    print(f"  {res['value_function']}")
    for f in res.get("plots", []):
        print(f"  wrote {f}")
    return 0


def _cmd_sweep(a) -> int:
    from .experiments.runner import sweep
    res = sweep(_load(a.system, a.set), a.seeds, a.first_seed, a.episodes, a.duration, a.workers,
                with_lqr=not a.no_lqr, progress=not a.json, scheduler=a.scheduler)
    if a.set:
        res["set"] = dict(a.set)        # the settings changed from the system's (also named in the text)
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['system']}: {res['regulated']}/{res['seeds']} regulated "
          f"({100 * res['success_rate']:.0f}%), seeds {a.first_seed}..{a.first_seed + a.seeds - 1}"
          + (f", with {', '.join(f'{k}={v!r}' for k, v in a.set)}" if a.set else ""))
    if res["median_time_to_regulate"] is not None:
        print(f"  median time to regulate {res['median_time_to_regulate']:.2f} s")
    if res["lqr_success_rate"] is not None:
        over = (f"over the {res['cost_ratio_seeds']} seed(s) where both are regulated" if res["cost_ratio_seeds"]
                else "(no seed where both are regulated)")
        print(f"  median cost J_SOL/J_LQR {_ratio(res['median_cost_ratio_vs_lqr'])} {over}; "
              f"LQR regulated {100 * res['lqr_success_rate']:.0f}%")
    print(f"  peak |u| {res['peak_abs_u']:.3g}; median episodes used {res['median_episodes_used']:g}; "
          f"wall {res['wall_time']:.1f} s on {res['workers']} workers")
    if res["failed_seeds"]:
        print(f"  not regulated: seeds {res['failed_seeds']}")
    return 0


def _cmd_bench(a) -> int:
    from .experiments.bench import bench_all, scaling_study, sweep_speedup
    res = bench_all(a.systems, a.repeat, progress=not a.json)
    if a.scaling or a.plot:
        plot = os.path.join(a.plot, "scaling.png") if a.plot else None
        if plot:
            os.makedirs(a.plot, exist_ok=True)
        res["scaling"] = scaling_study(plot=plot)
    if a.sweep:
        res["sweep"] = {name: sweep_speedup(name) for name in ("pendulum", "lorenz")}
    if a.sampled:
        from .experiments.bench import sampled_update_cost
        res["sampled"] = sampled_update_cost(("double_pendulum", "InvertedDoublePendulum-v5"), seed=100)
    if a.json:
        print(json.dumps(res))
        return 0
    print("medians; ratios are numpy baseline time / ours, measured in the same run")
    for name, r in res["systems"].items():
        print(f"{name} (p = {r['p']}, K = {r['K']}, native = {r['native']}):")
        print(f"  (a) control update, compiled from Python  {r['control_update_us']:9.1f} µs   "
              f"×{r['control_update_ratio_vs_numpy']:.1f} vs numpy")
        print(f"  (b) control update, numpy                 {r['numpy_control_update_us']:9.1f} µs")
        if r["c_step_us"] is not None and r["c_step_ratio_vs_numpy"] is not None:
            print(f"  (c) generated C step in a C loop          {r['c_step_us']:9.3f} µs   "
                  f"×{r['c_step_ratio_vs_numpy']:.0f} vs numpy")
        elif r["c_step_us"] is not None:
            print(f"  (c) generated C step in a C loop          {r['c_step_us']:9.3f} µs   "
                  f"(its {r['c_step_law']} law's update: not the one (a) and (b) time)")
        for N, d in r["identification"].items():
            print(f"  (d) N_d = {N:>4}: add {d['add_sample_us']:6.1f} µs, refit {d['refit_us']:7.1f} µs; "
                  f"numpy full refit {d['numpy_full_refit_us']:8.1f} µs (×{d['refit_speedup']:.1f})")
        print(f"  (e) learning run: {r['learning_run_simulated_s']:.1f} s simulated in "
              f"{r['learning_run_wall_s']:.2f} s wall = {r['real_time_factor']:.0f}× real time")
        print(f"  online control update with identification: ×{r['speedup_vs_numpy']:.1f} vs numpy "
              f"(N_d = {r['identification_database_size']})")
        print(f"  (f) peer (pysindy STLSQ refit + solve_ivp RK45 for P), N_d = {r['peer_database_size']}: "
              f"{r['peer_online_update_us']:.0f} µs against ours {r['ours_online_update_alternated_us']:.1f} µs, "
              f"alternated: ×{r['speedup_vs_peer']:.0f} vs peer")
    if "scaling" in res:
        sc = res["scaling"]
        print(f"scaling: SOL P update ~ p^{sc['sol_exponent_in_p']:.2f} = L^{sc['sol_exponent_in_L']:.2f}; "
              f"RLS update ~ L^{sc['rls_exponent_in_L']:.2f}")
        for row in sc["rows"]:
            print(f"  p = {row['p']:3d}  L = {row['L']:5d}  SOL {row['sol_p_update_us']:9.1f} µs   "
                  f"RLS {row['rls_update_us']:9.1f} µs")
        if sc.get("plot"):
            print(f"  wrote {sc['plot']}")
    if "sweep" in res:
        for name, sw in res["sweep"].items():
            print(f"sweep of {sw['seeds']} {name} seeds (median of {sw['repeat']}): {sw['workers']} workers "
                  f"{sw['parallel_s']:.2f} s vs serial {sw['serial_s']:.2f} s (×{sw['ratio']:.2f}, pairs "
                  f"×{sw['ratio_range'][0]:.2f}–{sw['ratio_range'][1]:.2f}); identical results: {sw['identical']}")
            steal = "" if sw["steal_s"] is None else (f"; host steal {sw['steal_s'][0]:.2f} s serial, "
                                                      f"{sw['steal_s'][1]:.2f} s pooled")
            print(f"  CPU of the pooled processes / serial: ×{sw['cpu_ratio']:.2f} (1 if two busy cores ran as "
                  f"fast as one){steal}")
    for case, r in res.get("sampled", {}).items():
        py, c = r["python_s"], r["c_instructions"]
        warm = (f"; warm starts ({r['warm_starts']}) {py['warm']['worst'] * 1e3:.2f} ms, "
                f"{c['warm']['worst'] / 1e6:.2f} M" if r["warm_starts"] else "")
        print(f"sampled-data law, {case} (p = {r['p']}, T = {r['hold'] * 1e3:g} ms, {r['updates']} updates, "
              f"squarings median {r['squarings']['median']:g}, worst {r['squarings']['worst']}): Python median "
              f"{py['control']['median'] * 1e3:.3f} ms, worst {py['control']['worst'] * 1e3:.3f} ms; C (host "
              f"instructions) median {c['control']['median'] / 1e6:.2f} M, worst {c['control']['worst'] / 1e6:.2f} M"
              f"{warm}; worst over median: Python ×{py['worst_over_median']:.2f}, C ×{c['worst_over_median']:.2f}")
    return 0


def _cmd_codegen(a) -> int:
    from .codegen import generate_system
    system = _load(a.system, a.set)
    out = a.out or os.path.join("generated", system.name)
    for path in generate_system(system, out, seed=a.seed):
        print(f"wrote {path}")
    return 0


def _cmd_robustness(a) -> int:
    from .experiments.robustness import run
    return run(a)


def _cmd_suggested(a) -> int:
    from .experiments.suggested import run
    return run(a)


def _cmd_codegen_bench(a) -> int:
    from .experiments.codegen_bench import run
    return run(a)


def _cmd_reproduce(a) -> int:
    from .experiments.reproduce import reproduce
    res = reproduce(a.out, a.systems, a.seed, a.workers, progress=not a.json)
    if a.json:
        print(json.dumps({"out": a.out, "wall_time": res["wall_time"], "systems": res["systems"]}))
    else:
        print(f"wrote {os.path.join(a.out, 'summary.md')} ({res['wall_time']:.1f} s)")
    return 0


def main(argv=None) -> int:
    """Entry point of the ``solcasadi`` console script."""
    a = _parser().parse_args(argv)
    try:
        return {"run": _cmd_run, "compare-lqr": _cmd_compare, "sweep": _cmd_sweep, "bench": _cmd_bench,
                "codegen": _cmd_codegen, "reproduce": _cmd_reproduce, "robustness": _cmd_robustness,
                "codegen-bench": _cmd_codegen_bench, "suggested": _cmd_suggested}[a.command](a)
    except SolcasadiError as e:
        print(f"solcasadi: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("solcasadi: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:         # output piped into head & co.: stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
