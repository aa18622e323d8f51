"""Measurements of the suggested settings: the zoo of user plants and the benchmarks.

``solcasadi suggested zoo [FILE.py:NAME ...] --seeds 20 --first-seed 0``
sweeps the plants of examples/systems/ (or the given ones) with the settings
their ``System`` gets when it has none (:func:`solcasadi.suggest_settings`), each
seed's learned policy also run again frozen from its x₀;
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

from solcasadi.settings import parse_assignment
from solcasadi.systems import System, get_system, load_system
from solcasadi import runs as runner

__all__ = ["sweep_system", "suggested_benchmark", "run", "ZOO_DIR", "BENCHMARKS"]

ZOO_DIR = Path(__file__).resolve().parents[1] / "examples" / "systems"

#: name -> (seeds, episodes, system keyword arguments) of the benchmarks' documented sweeps.
BENCHMARKS = {
    "pendulum": (50, None, {}),
    "lorenz": (20, None, {}),
    "cartpole": (20, 5, {}),
    "double_pendulum": (20, 10, {"angle_range": 0.1}),
}


def sweep_system(system: System, seeds: int = 20, first_seed: int = 0, episodes=None, workers: int = 1,
                 progress=False, frozen: bool = True) -> dict:
    """:func:`solcasadi.runs.sweep` of a System object, named by the system (with the frozen reruns)."""
    res = runner.sweep(system, seeds, first_seed, episodes, None, workers, True, progress, frozen=frozen)
    res["system"] = system.name
    return res


def suggested_benchmark(name: str, **overrides) -> System:
    """The benchmark ``name`` with its documented settings replaced by the suggested ones (plus overrides).

    As a System without settings gets them, at the benchmark's documented h: the time
    scale estimated from the linearisation (:meth:`System.estimated_time_scale`) and the
    exploration sized by the initial set (:meth:`System.initial_deviation`).
    """
    kw = BENCHMARKS[name][2]
    base = get_system(name) if not kw else importlib.import_module(
        f"solcasadi.systems.{name}").system(**kw)
    system = dataclasses.replace(base, settings=None, h=base.settings.h,
                                 episodes=int(BENCHMARKS[name][1] or base.episodes))
    if overrides:
        system = dataclasses.replace(system, settings=system.settings.with_(**overrides))
    return system


def _brief(res: dict, system: System) -> dict:
    out = {k: v for k, v in res.items() if k != "runs"}
    out["settings"] = system.settings.as_dict()
    out["times"] = [r["time_to_regulate"] for r in res["runs"]]
    out["ratios"] = [r.get("cost_ratio_vs_lqr") for r in res["runs"]]    # None: not comparable
    out["frozen_ratios"] = [r.get("frozen_cost_ratio_vs_lqr") for r in res["runs"]]
    return out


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

