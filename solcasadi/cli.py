"""The ``solcasadi`` command line (its contract: docs/contract.md).

Every argparse parser of the command is built here.  User errors (an unknown system,
a malformed --x0, a bad value) print one line ``solcasadi: error: ...`` and exit
with status 2, never a traceback.

SYSTEM is a benchmark name or ``FILE.py:NAME``, a user's file that defines a
:class:`~solcasadi.System` (or a zero-argument function returning one) called NAME;
a file that cannot give its system is a user error too.  ``bench``,
``codegen-bench`` and ``suggested`` run the measurements of the source tree's
``benchmarks/`` folder.
"""

from __future__ import annotations

import argparse
import copy
import importlib
import json
import math
import os
import sys
from pathlib import Path

from . import __version__
from .exceptions import ParameterError, SolcasadiError
from .systems import SYSTEMS
from .systems.spec import is_file_spec, split_file_spec

__all__ = ["main", "parser"]


# --- argument types: each a one-line message ---------------------------------------------------------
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


def _int(s: str, low: int) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"{s!r} must be >= {low}")
    return v


def _positive_int(s: str) -> int:
    return _int(s, 1)


def _seed(s: str) -> int:
    return _int(s, 0)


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


def _benchmark_name(s: str) -> str:
    if s not in SYSTEMS:
        raise argparse.ArgumentTypeError(f"unknown system {s!r} (choose from {', '.join(SYSTEMS)})")
    return s


def _setting(s: str) -> tuple:
    """``NAME=VALUE`` of ``--set`` (:func:`solcasadi.settings.parse_assignment`)."""
    from .settings import parse_assignment
    try:
        return parse_assignment(s)
    except SolcasadiError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


_SYSTEM_HELP = f"a benchmark ({', '.join(SYSTEMS)}) or FILE.py:NAME, a System in a Python file"
_SET_HELP = ("change one setting for this command, e.g. --set identification.ridge=1e-3 or the 0.6 name "
             "--set ridge=1e-3 (repeatable; the names: docs/settings.rst)")


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's error contract: one line on stderr, exit status 2 (no usage block)."""

    def error(self, message):
        self.exit(2, f"solcasadi: error: {' '.join(str(message).split())} (see {self.prog} --help)\n")


def _add_system(p, nargs=None) -> None:
    p.add_argument("system", type=_system, metavar="SYSTEM", nargs=nargs,
                   help=_SYSTEM_HELP + (" (one or more)" if nargs == "+" else ""))


def _add_set(p) -> None:
    p.add_argument("--set", type=_setting, action="append", default=[], metavar="NAME=VALUE", help=_SET_HELP)
    p.add_argument("--system-set", type=_setting, action="append", default=[], metavar="FIELD=VALUE",
                   help="change one field of the System for this command, e.g. --system-set time_scale=0.02 "
                        "(repeatable; a system with suggested settings gets them again for the new fields)")


def _add_x0(p) -> None:
    p.add_argument("--x0", type=_finite_float, nargs="+", metavar="X", help="initial state (default: drawn with --seed)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of x0 and of the exploration (default 0)")


def _add_seeds(p, default: int = 20) -> None:
    p.add_argument("--seeds", type=_positive_int, default=default, help=f"number of seeds (default {default})")
    p.add_argument("--first-seed", type=_seed, default=0, help="first seed (default 0)")


def _spread(s: str) -> float:
    v = _finite_float(s)
    if not 0 <= v < 1:
        raise argparse.ArgumentTypeError(f"a prior spread must be in [0, 1), got {s!r}")
    return v


def _add_prior_spread(p, sweep: bool = False) -> None:
    p.add_argument("--prior-spread", type=_spread, metavar="S",
                   help="give the controller a wrong prior: the system's physics with every parameter scaled by "
                        "its own factor in [1-S, 1+S], drawn with " + ("each seed" if sweep else "--seed")
                        + (" (and run LQR on the prior and SOL without it beside)" if sweep else ""))


def parser() -> argparse.ArgumentParser:
    """The ``solcasadi`` argument parser (every subcommand and option)."""
    p = _Parser(prog="solcasadi", description="Structured Online Learning control with CasADi.")
    p.add_argument("--version", action="version", version=f"solcasadi {__version__}",
                   help="print the version and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("run", help="online learning on a benchmark or a user's system")
    _add_system(r)
    _add_x0(r)
    r.add_argument("--episodes", type=_positive_int, help="learning episodes (default: the system's)")
    r.add_argument("--duration", type=_positive_float, help="seconds per episode (default: the system's)")
    r.add_argument("--exact-derivative", action="store_true", help="identify from the exact ẋ, not differences")
    r.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    _add_prior_spread(r)
    _add_set(r)

    c = sub.add_parser("compare-lqr", help="SOL and LQR from the same x0 (the paper's Fig. pend/pend1)")
    _add_system(c)
    _add_x0(c)
    c.add_argument("--episodes", type=_positive_int, default=1,
                   help="episodes of the online trial before the learned policy is frozen (default 1)")
    c.add_argument("--duration", type=_positive_float, help="seconds of each run (default: the system's)")
    c.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    _add_prior_spread(c)
    _add_set(c)

    s = sub.add_parser("sweep", help="success rate over seeded starts")
    _add_system(s)
    _add_seeds(s)
    s.add_argument("--episodes", type=_positive_int, help="learning episodes per seed (default: the system's)")
    s.add_argument("--duration", type=_positive_float, help="seconds per episode (default: the system's)")
    s.add_argument("--workers", type=_positive_int, help="processes (default: every core)")
    s.add_argument("--no-lqr", action="store_true", help="skip the LQR baseline")
    s.add_argument("--frozen", action="store_true",
                   help="also run each seed's learned policy again from its x0, frozen (the cost without learning)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a dask.distributed cluster at ADDRESS (needs the dask extra)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    _add_prior_spread(s, sweep=True)
    _add_set(s)

    g = sub.add_parser("codegen", help="embedded C of the whole online SOL step, plant and example")
    _add_system(g)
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

    rb = sub.add_parser("robustness", help="noise, plant faults and actuator limits",
                        description="Robustness measurements (noise, fault, actuator limits).")
    rsub = rb.add_subparsers(dest="measurement", required=True, metavar="MEASUREMENT", parser_class=_Parser)
    from .robustness import NOISE_LEVELS, NOISE_VARIANTS
    from .settings import SATURATIONS
    for name, what in (("noise", "measurement noise against σ"), ("fault", "a plant fault mid-run"),
                       ("limits", "actuator limits")):
        q = rsub.add_parser(name, help=what)
        _add_system(q, "+" if name == "noise" else None)
        _add_seeds(q)
        q.add_argument("--json", action="store_true", help="print one JSON object")
        q.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
        if name == "noise":
            q.add_argument("--sigmas", type=float, nargs="+", default=list(NOISE_LEVELS),
                           help="noise σ as fractions of each state's RMS (default: %(default)s)")
            q.add_argument("--variants", nargs="+", choices=NOISE_VARIANTS, default=["sol", "lqr"],
                           help="controllers to run (default: sol lqr)")
            q.add_argument("--scale", choices=("rms", "initial"), default="rms",
                           help="the state scale σ is a fraction of (default rms)")
            q.add_argument("--data", metavar="DIR", help="write noise_SYSTEM[_initial].json there")
        if name == "fault":
            q.add_argument("--fault", choices=("gain", "mass"), default="gain",
                           help="what changes at --t-fault (default gain)")
            q.add_argument("--t-fault", type=_positive_float, default=5.0, help="time of the fault in s (default 5)")
            q.add_argument("--duration", type=_positive_float, default=15.0, help="seconds per run (default 15)")
        if name == "limits":
            q.add_argument("--bound", type=_positive_float, nargs="+", required=True,
                           help="input bounds |u| <= BOUND to measure, one run set per value")
            q.add_argument("--saturation", nargs="+", choices=SATURATIONS, default=list(SATURATIONS),
                           help="saturation laws to compare (default: all)")
            q.add_argument("--episodes", type=_positive_int, default=1, help="learning episodes per run (default 1)")

    ck = sub.add_parser("check", help="the problem's diagnostics before any run (bases, time scale, "
                                      "stabilisability, sets)")
    _add_system(ck)
    ck.add_argument("--json", action="store_true", help="print one JSON object")
    _add_set(ck)

    b = sub.add_parser("bench", help="speed of the online loop, as ratios against plain numpy (benchmarks/)")
    b.add_argument("--systems", nargs="+", choices=SYSTEMS, metavar="SYSTEM", help="default: all")
    b.add_argument("--repeat", type=_positive_int, default=30, help="timing batches per median (default 30)")
    b.add_argument("--scaling", action="store_true", help="also the P-update cost against p, beside RLS")
    b.add_argument("--sweep", action="store_true", help="also 20-seed pendulum and lorenz sweeps, 2 workers against serial")
    b.add_argument("--sampled", action="store_true",
                   help="also the sampled-data law's update cost, median and worst, in Python and in the generated C "
                        "(valgrind), on the double pendulum and InvertedDoublePendulum-v5 (needs the gym extra)")
    b.add_argument("--scale", action="store_true",
                   help="also codegen, sizes and step times of the coupled-pendulum chain from n = 2 to 16 "
                        "(examples/systems/coupled_pendulums.py), C beside Python")
    b.add_argument("--scale-sizes", nargs="+", type=_positive_int, metavar="N",
                   help="the chain's state dimensions for --scale (even; default 2 4 ... 16)")
    b.add_argument("--plot", metavar="DIR", help="write the scaling plots into DIR")
    b.add_argument("--json", action="store_true", help="print one JSON object")

    cb = sub.add_parser("codegen-bench", help="size and speed of the generated C (benchmarks/)")
    cb.add_argument("systems", nargs="*", type=_benchmark_name, metavar="SYSTEM",
                    help=f"benchmarks (default all: {', '.join(SYSTEMS)})")
    cb.add_argument("--p13", action="store_true", help="also a p = 13 problem (double-pendulum bases, stand-in plant)")
    cb.add_argument("--cflags", default=None, help="compiler flags (default: the generated Makefile's)")
    cb.add_argument("--arch", default=None, help="ARCH flags (default: -march=native when gcc accepts it; '' for none)")
    cb.add_argument("--repeat", type=_positive_int, default=1,
                    help="runs of the bench per problem (median and range reported)")

    sg = sub.add_parser("suggested", help="success rates with the suggested settings (benchmarks/)")
    sg.add_argument("what", choices=("zoo", "benchmarks"), help="the zoo of user plants, or the four benchmarks")
    sg.add_argument("targets", nargs="*", help="FILE.py:NAME (zoo; default: every file of examples/systems/) "
                    "or benchmark names (default: all four)")
    sg.add_argument("--seeds", type=_positive_int, default=None,
                    help="seeds per plant (default: 20, or the benchmark's own)")
    sg.add_argument("--first-seed", type=_seed, default=0, help="first seed (default 0)")
    sg.add_argument("--workers", type=_positive_int, default=1, help="processes (default 1)")
    _add_set(sg)
    return p


# --- output ------------------------------------------------------------------------------------------
def _num(v: float, digits: int = 4) -> str:
    """A cost or a time with ``digits`` significant digits (small costs do not read 0.000)."""
    return f"{v + 0.0:#.{digits}g}" if math.isfinite(v) else str(v)     # + 0.0: no "-0"; #: keep 12.00


def _cost(r: dict) -> str:
    """A cost for the text output, marked n/c when it is not comparable (run not regulated)."""
    return _num(r["cost"]) + ("" if r.get("cost_comparable", True) else " (n/c)")


def _ratio(v) -> str:
    return "n/c" if v is None else _num(v)


def _print_run(res: dict) -> None:
    print(f"{res['system']} from x0 = {res['x0']} (seed {res['seed']}, ẋ: {res['derivative']})")
    reg = (f"regulated at t = {_num(res['time_to_regulate'])} s" if res["regulated"]
           else f"NOT regulated (stop: {res['stop']})")
    print(f"  {reg}; cost J = {_cost(res)}; episodes used {res['episodes_used']}; "
          f"wall {res['wall_time']:.2f} s for {res['steps']} samples")
    if res.get("diagnosis"):
        print(f"  why: {res['diagnosis']}")
    if res.get("prior_used"):
        print(f"  prior: projected onto Φ with relative residual {res['prior_residual']:.3g}; its weight in the "
              f"last fit {res['prior_weight']:.3g} samples")
    print("  identified model:")
    for eq in res["identified"]:
        print(f"    {eq}")
    print(f"  {res['value_function']}")


def _check_out(path: str, what: str) -> str:
    """A folder to write into: refused in one line when it is a file or cannot be made."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise ParameterError(f"{what} {path!r} is a file, not a folder")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise ParameterError(f"{what} {path!r} cannot be made: {e.strerror or e}") from None
    if not os.access(path, os.W_OK):
        raise ParameterError(f"{what} {path!r} is not writable")
    return path


#: System fields ``--system-set`` may change (the contract's, less the functions).
_SYSTEM_FIELDS = ("gamma", "x_ref", "initial_low", "initial_high", "domain_low", "domain_high", "tolerance",
                  "duration", "episodes", "u_min", "u_max", "reset_P", "h", "time_scale", "invariant_states",
                  "Q", "R")
#: Fields the suggested settings are derived from: a system with suggested settings gets them again.
_SUGGESTION_INPUTS = ("h", "time_scale", "episodes", "u_min", "u_max", "Q", "R", "x_ref", "invariant_states")


def _with_system_fields(system, changes):
    """A copy of ``system`` with the ``--system-set`` changes (suggested settings derived again for them)."""
    import dataclasses
    import difflib
    import numpy as np
    changes = dict(changes)
    for k in changes:
        if k not in _SYSTEM_FIELDS:
            close = difflib.get_close_matches(k, _SYSTEM_FIELDS, n=2, cutoff=0.6)
            raise ParameterError(f"--system-set: {k!r} is not a System field that can be set"
                                 + (f"; did you mean {' or '.join(map(repr, close))}?" if close
                                    else f" (one of {', '.join(_SYSTEM_FIELDS)})"))
    vec = {k: np.asarray(v, float) for k, v in changes.items()
           if k in ("x_ref", "initial_low", "initial_high", "domain_low", "domain_high", "u_min", "u_max", "Q", "R")
           and v is not None}
    changes.update(vec)
    if "invariant_states" in changes:
        changes["invariant_states"] = tuple(changes["invariant_states"])
    rederive = [k for k in changes if k in _SUGGESTION_INPUTS]
    if rederive and getattr(system, "_suggested", False):
        changes["settings"] = None
        if "h" not in changes:
            changes["h"] = None
    elif {"h", "time_scale"} & set(changes):
        raise ParameterError(f"--system-set {'/'.join(sorted({'h', 'time_scale'} & set(changes)))}: system "
                             f"{system.name!r} has documented settings, which these fields do not shape; change "
                             "the settings with --set (e.g. --set h=0.002)")
    return dataclasses.replace(system, **changes)


def _load(spec, changes=(), system_changes=()):
    """The system of SYSTEM, with the ``--system-set`` and ``--set`` changes applied to a copy."""
    from .systems import load_system
    system = load_system(spec)
    if system_changes:
        system = _with_system_fields(system, system_changes)
    if changes:
        system = copy.copy(system)
        system.settings = system.settings.with_(**dict(changes))
    return system


def _with_prior(system, seed: int, spread):
    """The system with the wrong prior of ``--prior-spread`` drawn with ``seed`` (unchanged without it)."""
    if spread is None:
        return system
    from .runs import with_wrong_prior
    return with_wrong_prior(system, seed, spread)


def _benchmark(name: str):
    """The module ``benchmarks/NAME.py`` of the source tree (the benchmarks are not installed)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "benchmarks" / f"{name}.py").is_file():
        raise SolcasadiError("this command runs the measurements in the benchmarks/ folder of solcasadi's source "
                             "tree, which this installation does not have; run it from a checkout (pip install -e .)")
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    return importlib.import_module(f"benchmarks.{name}")


# --- commands ----------------------------------------------------------------------------------------
def _cmd_run(a) -> int:
    from .runs import run_learning
    plot = _check_out(a.plot, "--plot") if a.plot else None
    system = _with_prior(_load(a.system, a.set, a.system_set), a.seed, a.prior_spread)
    res, ctrl, traj = run_learning(system, a.x0, a.seed, a.episodes, a.duration, a.exact_derivative,
                                   progress=not a.json)
    if plot:
        from .plots import plot_learning, plot_states_control
        nm = system.name
        res["plots"] = [
            plot_states_control(traj, os.path.join(plot, f"{nm}_states.png"), f"{nm}: SOL (last episode)"),
            plot_learning(traj, os.path.join(plot, f"{nm}_vpe.png"), f"{nm}: V, P, prediction error"),
        ]
    if a.json:
        print(json.dumps(res))
    else:
        _print_run(res)
        for f in res.get("plots", []):
            print(f"  wrote {f}")
    return 0


def _cmd_compare(a) -> int:
    from .runs import compare_lqr
    plot = _check_out(a.plot, "--plot") if a.plot else None
    res, trajs = compare_lqr(_with_prior(_load(a.system, a.set, a.system_set), a.seed, a.prior_spread), a.x0,
                             a.seed, a.duration, progress=not a.json, episodes=a.episodes)
    if plot:
        from .plots import plot_comparison, plot_learning
        tag = "_".join(f"{v:g}" for v in res["x0"])
        # a cost that is not comparable shows as n/c, not as a number beside the others
        costs = {label: (res[k]["cost"] if res[k]["cost_comparable"] else None) for label, k in
                 (("LQR", "lqr"), ("SOL (learned)", "sol"), ("SOL (online trial)", "sol_online"))}
        res["plots"] = [
            plot_comparison({"LQR": trajs["lqr"], "SOL (learned)": trajs["sol"]},
                            os.path.join(plot, f"compare_lqr_{tag}.png"), f"x0 = {res['x0']}", costs),
            plot_comparison({"SOL (online trial)": trajs["sol_online"]},
                            os.path.join(plot, f"online_trial_{tag}.png"), f"x0 = {res['x0']}", costs),
            plot_learning(trajs["sol_online"], os.path.join(plot, f"online_trial_vpe_{tag}.png"),
                          "online trial: V, P, prediction error"),
        ]
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['system']} from x0 = {res['x0']}, γ = {res['gamma']}")
    print(f"  {'run':<19} {'cost J':>12}   time to regulate")
    for key, label in (("lqr", "LQR"), ("sol", "SOL (learned)"), ("sol_online", "SOL (online trial)")):
        r = res[key]
        t = f"{_num(r['time_to_regulate'])} s" if r["regulated"] else "not regulated"
        print(f"  {label:<19} {_cost(r):>12}   {t}")
    for key, label in (("sol_online", "online trial"), ("sol", "learned"), ("lqr", "LQR")):
        if res[key].get("diagnosis"):
            print(f"  why not regulated ({label}): {res[key]['diagnosis']}")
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
    from .runs import sweep
    res = sweep(_load(a.system, a.set, a.system_set), a.seeds, a.first_seed, a.episodes, a.duration, a.workers,
                with_lqr=not a.no_lqr, progress=not a.json, scheduler=a.scheduler, frozen=a.frozen,
                prior_spread=a.prior_spread)
    if a.set:
        res["set"] = dict(a.set)        # the settings changed from the system's (also named in the text)
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['system']}: {res['regulated']}/{res['seeds']} regulated "
          f"({100 * res['success_rate']:.0f}%), seeds {a.first_seed}..{a.first_seed + a.seeds - 1}"
          + (f", with {', '.join(f'{k}={v!r}' for k, v in a.set)}" if a.set else ""))
    if res["median_time_to_regulate"] is not None:
        print(f"  median time to regulate {_num(res['median_time_to_regulate'])} s")
    if res["lqr_success_rate"] is not None:
        over = (f"over the {res['cost_ratio_seeds']} seed(s) where both are regulated" if res["cost_ratio_seeds"]
                else "(no seed where both are regulated)")
        print(f"  median cost J_SOL/J_LQR {_ratio(res['median_cost_ratio_vs_lqr'])} {over}; "
              f"LQR regulated {100 * res['lqr_success_rate']:.0f}%")
    if "frozen_regulated" in res:
        print(f"  frozen learned policy from the same x0: {res['frozen_regulated']}/{res['seeds']} regulated"
              + (f", median cost J_frozen/J_LQR {_ratio(res['median_frozen_cost_ratio_vs_lqr'])}"
                 if res.get("median_frozen_cost_ratio_vs_lqr") is not None else ""))
    print(f"  peak |u| {_num(res['peak_abs_u'])}; median episodes used {res['median_episodes_used']:g}; "
          f"wall {res['wall_time']:.1f} s on {res['workers']} workers")
    if "prior_spread" in res:
        _print_prior_table(res)
    if res["failed_seeds"]:
        print(f"  not regulated: seeds {res['failed_seeds']}")
        for r in [r for r in res["runs"] if not r["regulated"]][:5]:
            print(f"    seed {r['seed']}: {r['diagnosis']}")
    return 0


def _print_prior_table(res: dict) -> None:
    """The wrong-prior comparison of a sweep: SOL with and without the prior, LQR on the prior and on the truth."""
    N = res["seeds"]
    print(f"  wrong priors (every parameter × its own U[{1 - res['prior_spread']:g}, {1 + res['prior_spread']:g}]), "
          f"median projection residual {_ratio(res['median_prior_residual'])}:")
    print(f"    {'controller':<24} {'first episode':>14} {'all episodes':>13}")
    lines = [("SOL with the prior", res["first_episode_regulated"], res["regulated"]),
             ("SOL without the prior", res["no_prior_first_episode_regulated"], res["no_prior_regulated"]),
             ("LQR on the prior", res["lqr_prior_regulated"], None)]
    if res.get("lqr_regulated") is not None:
        lines.append(("LQR on the truth", res["lqr_regulated"], None))
    for label, first, total in lines:
        print(f"    {label:<24} {f'{first}/{N}':>14} {(f'{total}/{N}' if total is not None else '-'):>13}")


def _cmd_codegen(a) -> int:
    from .codegen import generate_system
    system = _load(a.system, a.set, a.system_set)
    out = _check_out(a.out or os.path.join("generated", system.name), "--out")
    for path in generate_system(system, out, seed=a.seed):
        print(f"wrote {path}")
    if system.prior is not None:
        print(f"the controller starts on {system.name}'s prior model and draws each fit towards it "
              "(its projection onto Φ is baked into the C)")
    return 0


def _cmd_reproduce(a) -> int:
    from .experiments.reproduce import reproduce
    res = reproduce(_check_out(a.out, "--out"), a.systems, a.seed, a.workers, progress=not a.json)
    if a.json:
        print(json.dumps({"out": a.out, "wall_time": res["wall_time"], "systems": res["systems"]}))
    else:
        print(f"wrote {os.path.join(a.out, 'summary.md')} ({res['wall_time']:.1f} s)")
    return 0


def _cmd_robustness(a) -> int:
    from . import robustness as rb
    plot = _check_out(a.plot, "--plot") if a.plot else None
    if a.measurement == "noise":
        if any(sg < 0 or not math.isfinite(sg) for sg in a.sigmas):
            raise ParameterError(f"--sigmas must be finite fractions >= 0, got {a.sigmas}")
        tag = "" if a.scale == "rms" else f"_{a.scale}"
        allres = [rb.noise_sweep(n, a.sigmas, a.seeds, a.first_seed, a.variants, progress=not a.json, scale=a.scale)
                  for n in a.system]
        res = {"system": ",".join(r["system"] for r in allres), "results": allres,
               "wall_time": sum(r["wall_time"] for r in allres), "plots": []}
        if a.data:
            _check_out(a.data, "--data")
            for r in allres:
                with open(os.path.join(a.data, f"noise_{r['system']}{tag}.json"), "w") as f:
                    json.dump(r, f, indent=1)
        if plot:
            res["plots"].append(rb.plot_noise(allres, os.path.join(plot, f"noise_{'_'.join(r['system'] for r in allres)}"
                                                                         f"{tag}.png")))
        lines = rb.noise_table(allres).splitlines()
    elif a.measurement == "fault":
        res = rb.fault_sweep(a.system, a.fault, a.seeds, a.first_seed, a.t_fault, a.duration, progress=not a.json)
        if plot:
            name = res["system"]
            st = _load(a.system).settings.with_(**rb.FORGET_DEFAULTS)
            r0, _, tr = rb.run_fault(a.system, a.fault, a.first_seed, a.t_fault, a.duration, st)
            r1, _, tr1 = rb.run_fault(a.system, a.fault, a.first_seed, a.t_fault, a.duration)
            res["plots"] = [rb.plot_fault(tr, r0, os.path.join(plot, f"fault_{a.fault}_{name}_forget.png")),
                            rb.plot_fault(tr1, r1, os.path.join(plot, f"fault_{a.fault}_{name}_fifo.png"))]
        lines = [f"forgetting={r['forgetting']!s:<5}: {100 * r['success_rate']:5.1f} % regulated after the fault; "
                 f"median |B error| at end {_num(r['median_B_error_end'])}; median forgets {r['median_forgets']:g}"
                 for r in res["table"]]
    else:
        res = rb.limits_sweep(a.system, a.bound, a.seeds, a.first_seed, tuple(a.saturation),
                              progress=not a.json, episodes=a.episodes)
        lines = [f"{r['saturation']:<5} |u| <= {r['bound']:g}: {100 * r['success_rate']:5.1f} % regulated"
                 f" (median episodes {r['median_episodes_used']:g}, peak |u| {_num(r['peak_abs_u'])})"
                 for r in res["table"]]
    if a.json:
        print(json.dumps(res))
    else:
        print(f"{res['system']} ({a.seeds} seeds from {a.first_seed}, wall {res['wall_time']:.0f} s)")
        for line in lines + [f"wrote {f}" for f in res.get("plots", [])]:
            print("  " + line)
    return 0


def _cmd_check(a) -> int:
    from .check import check
    res = check(_load(a.system, a.set, a.system_set))
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['system']}: n = {res['n']} states, m = {res['m']} inputs, p = {res['p']} bases, "
          f"K = {res['K']} regressor columns")
    phi = ", ".join(f"{k} = {_num(v)}" for k, v in res["phi_at_reference"].items()) or "all 0"
    print(f"  Φ(x_ref): {phi}")
    print(f"  input gain ∂f/∂u at x_ref: {[[_num(v) for v in row] for row in res['input_gain']]}")
    eig = ", ".join(f"{_num(re)}{'' if im == 0 else f'{im:+.4g}j'}" for re, im in res["open_loop_eigenvalues"])
    print(f"  open-loop eigenvalues at x_ref: {eig}; stabilisable: {'yes' if res['stabilisable'] else 'NO'}")
    print(f"  time scale {_num(res['time_scale'])} s ({res['time_scale_source']}); {res['settings_source']} "
          f"settings: h = {_num(res['settings']['h'])} s, control every {res['settings']['control_every']} samples, "
          f"first fit after {res['settings']['identification']['min_samples']} samples, exploration peak "
          f"{_num(res['settings']['exploration']['amplitude'])} for {_num(res['settings']['exploration']['time'])} s")
    print(f"  initial set inside D: {'yes' if res['initial_set_inside_domain'] else 'NO'}")
    for w in res["warnings"]:
        print(f"  note: {w}")
    if not res["warnings"]:
        print("  nothing to note")
    return 0


def _cmd_bench(a) -> int:
    return _benchmark("online").report(a)


def _cmd_codegen_bench(a) -> int:
    return _benchmark("codegen").run(a)


def _cmd_suggested(a) -> int:
    return _benchmark("suggested").run(a)


_COMMANDS = {"run": _cmd_run, "compare-lqr": _cmd_compare, "sweep": _cmd_sweep, "bench": _cmd_bench, "check": _cmd_check,
             "codegen": _cmd_codegen, "reproduce": _cmd_reproduce, "robustness": _cmd_robustness,
             "codegen-bench": _cmd_codegen_bench, "suggested": _cmd_suggested}


def main(argv=None) -> int:
    """Entry point of the ``solcasadi`` console script."""
    a = parser().parse_args(argv)
    try:
        return _COMMANDS[a.command](a)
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
