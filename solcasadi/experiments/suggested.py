"""Measurements of the suggested settings: the zoo of user plants and the benchmarks.

``solcasadi suggested zoo [FILE.py:NAME ...] --seeds 20 --first-seed 0``
sweeps the plants of examples/systems/ (or the given ones) with the settings
their ``System`` gets when it has none (:func:`solcasadi.suggest_settings`);
``... benchmarks`` sweeps the four benchmarks with their documented settings
replaced by the suggested ones; ``--set FIELD=VALUE`` overrides one of the
suggested settings (for ablations).  Each prints one JSON line per plant (the
sweep report without the per-seed rows, plus the settings used).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
from pathlib import Path

from ..settings import parse_assignment
from ..suggest import suggest_settings
from ..systems import System, get_system, load_system
from . import runner

__all__ = ["sweep_system", "suggested_benchmark", "add_arguments", "run", "ZOO_DIR", "BENCHMARKS"]

DESCRIPTION = "success rates with the suggested settings: the zoo of user plants, or the benchmarks"

ZOO_DIR = Path(__file__).resolve().parents[2] / "examples" / "systems"

#: name -> (seeds, episodes, system keyword arguments) of the benchmarks' documented sweeps.
BENCHMARKS = {
    "pendulum": (50, None, {}),
    "lorenz": (20, None, {}),
    "cartpole": (20, 5, {}),
    "double_pendulum": (20, 10, {"angle_range": 0.1}),
}


def sweep_system(system: System, seeds: int = 20, first_seed: int = 0, episodes=None, workers: int = 1,
                 progress=False) -> dict:
    """:func:`solcasadi.experiments.runner.sweep` of a System object, named by the system."""
    res = runner.sweep(system, seeds, first_seed, episodes, None, workers, True, progress)
    res["system"] = system.name
    return res


def suggested_benchmark(name: str, **overrides) -> System:
    """The benchmark ``name`` with its documented settings replaced by the suggested ones (plus overrides)."""
    kw = BENCHMARKS[name][2]
    base = get_system(name) if not kw else importlib.import_module(
        f"solcasadi.systems.{name}").system(**kw)
    s = suggest_settings(base.problem(), base.settings.h, time_scale=base.time_scale,
                         episodes=int(BENCHMARKS[name][1] or base.episodes), **overrides)
    return dataclasses.replace(base, settings=s, h=s.h)


def _brief(res: dict, system: System) -> dict:
    out = {k: v for k, v in res.items() if k != "runs"}
    out["settings"] = {k: v for k, v in system.settings.as_dict().items()
                       if k in ("h", "control_every", "threshold", "capacity", "min_samples", "ridge",
                                "p_substeps", "explore_amplitude", "explore_time", "explore_episodes")}
    out["times"] = [r["time_to_regulate"] for r in res["runs"]]
    out["ratios"] = [r.get("cost_ratio_vs_lqr") for r in res["runs"]]    # None: not comparable
    return out


def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``solcasadi suggested``."""
    ap.add_argument("what", choices=("zoo", "benchmarks"))
    ap.add_argument("targets", nargs="*", help="FILE.py:NAME (zoo; default: every file of examples/systems/) "
                    "or benchmark names (default: all four)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per plant (default: 20, or the benchmark's own)")
    ap.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a suggested setting (VALUE read as by run --set), e.g. --set explore_amplitude=20")
    return ap


def main(argv=None) -> int:
    """``solcasadi suggested ...`` as a function: parse ``argv`` and :func:`run`."""
    return run(add_arguments(argparse.ArgumentParser(prog="solcasadi suggested", description=DESCRIPTION))
               .parse_args(argv))


def run(a: argparse.Namespace) -> int:
    """Sweep the zoo or the benchmarks with the suggested settings (one JSON line each); the exit code."""
    over = dict(parse_assignment(item) for item in a.set)
    if a.what == "zoo":
        specs = a.targets or [f"{p}:system" for p in sorted(ZOO_DIR.glob("*.py"))]
        for spec in specs:
            system = load_system(spec)
            if over:
                system = dataclasses.replace(system, settings=system.settings.with_(**over))
            res = sweep_system(system, a.seeds or 20, a.first_seed, workers=a.workers)
            out = _brief(res, system)
            out["overrides"] = over
            print(json.dumps(out), flush=True)
    else:
        for name in a.targets or list(BENCHMARKS):
            seeds, episodes, _ = BENCHMARKS[name]
            system = suggested_benchmark(name, **over)
            res = sweep_system(system, a.seeds or seeds, a.first_seed, episodes, workers=a.workers)
            out = _brief(res, system)
            out["overrides"] = over
            print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
