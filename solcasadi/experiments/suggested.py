"""Measurements of the suggested settings: the zoo of user plants and the benchmarks.

``python -m solcasadi.experiments.suggested zoo [FILE.py:NAME ...] --seeds 20 --first-seed 0``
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
import sys
from pathlib import Path

from ..suggest import suggest_settings
from ..systems import System, get_system
from . import runner

__all__ = ["load_system", "sweep_system", "suggested_benchmark", "ZOO_DIR", "BENCHMARKS"]

ZOO_DIR = Path(__file__).resolve().parents[2] / "examples" / "systems"

#: name -> (seeds, episodes, system keyword arguments) of the benchmarks' documented sweeps.
BENCHMARKS = {
    "pendulum": (50, None, {}),
    "lorenz": (20, None, {}),
    "cartpole": (20, 5, {}),
    "double_pendulum": (20, 10, {"angle_range": 0.1}),
}


def load_system(spec: str) -> System:
    """``FILE.py:NAME`` (NAME default ``system``): a System, or a zero-argument callable returning one."""
    path, _, name = spec.partition(":")
    name = name or "system"
    mod_name = f"_solcasadi_user_{Path(path).stem}"
    spec_ = importlib.util.spec_from_file_location(mod_name, path)
    mod = importlib.util.module_from_spec(spec_)
    sys.modules[mod_name] = mod
    spec_.loader.exec_module(mod)
    obj = getattr(mod, name)
    return obj if isinstance(obj, System) else obj()


def sweep_system(system: System, seeds: int = 20, first_seed: int = 0, episodes=None, workers: int = 1,
                 progress=False) -> dict:
    """:func:`solcasadi.experiments.runner.sweep` on a System object.

    Registered in the sweep's per-process cache under its name first, so that
    the sweep (which takes a name) runs this very object.
    """
    key = f"{system.name}@{id(system)}"
    runner._SWEEP_SYSTEMS.pop(key, None)
    problem, plant, make_plant = system.problem(), system.plant(), system.plant
    system.problem = lambda: problem
    system.plant = lambda native=None: plant if native is None else make_plant(native)
    runner._SWEEP_SYSTEMS[key] = system
    try:
        res = runner.sweep(key, seeds, first_seed, episodes, None, workers, True, progress)
    finally:
        runner._SWEEP_SYSTEMS.pop(key, None)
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
    out["ratios"] = [r["cost"] / r["lqr_cost"] if r["regulated"] and r.get("lqr_regulated") else None
                     for r in res["runs"]]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m solcasadi.experiments.suggested")
    ap.add_argument("what", choices=("zoo", "benchmarks"))
    ap.add_argument("targets", nargs="*", help="FILE.py:NAME (zoo) or benchmark names")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a suggested setting (a JSON value), e.g. --set explore_amplitude=20")
    a = ap.parse_args(argv)
    over = {}
    for item in a.set:
        k, _, v = item.partition("=")
        over[k] = json.loads(v)
    if a.what == "zoo":
        specs = a.targets or [str(p) for p in sorted(ZOO_DIR.glob("*.py"))]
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
