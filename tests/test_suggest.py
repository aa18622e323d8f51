"""Suggested settings: valid for every zoo plant and benchmark, the rules as documented, and a zoo plant learning with them."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B
from solcasadi.runs import run_learning
from solcasadi import load_system
from solcasadi.suggest import DEFAULT_TIME_SCALE
from solcasadi.systems import SYSTEMS, System, get_system

ZOO = sorted((Path(__file__).resolve().parents[1] / "examples" / "systems").glob("*.py"))


def test_the_zoo_has_five_plants_with_two_inputs_and_bounds_among_them():
    systems = [load_system(f"{p}:system") for p in ZOO]
    assert len(systems) >= 5
    assert any(s.m >= 2 for s in systems)
    assert any(s.u_min is not None and np.all(np.isfinite(s.u_min)) for s in systems)


@pytest.mark.parametrize("path", ZOO, ids=[p.stem for p in ZOO])
def test_a_zoo_plant_without_settings_gets_the_suggested_ones(path):
    system = load_system(f"{path}:system")
    pr = system.problem()
    s = system.settings
    expected = sc.suggest_settings(pr, system.h, time_scale=system.time_scale, episodes=system.episodes)
    assert s == expected
    assert s.exploration.amplitude > 0 and s.exploration.time > 0          # the controller acts
    assert s.identification.min_samples >= 2 * pr.K and s.database.capacity >= s.identification.min_samples
    assert s.exploration.time >= 2 * s.identification.min_samples * s.h              # the first fit sees explored data
    if system.u_min is not None:
        assert s.exploration.amplitude <= 0.125 * float(np.min(system.u_max - system.u_min)) + 1e-12


@pytest.mark.parametrize("name", SYSTEMS)
def test_suggested_settings_are_valid_for_each_benchmark(name):
    system = get_system(name)
    pr = system.problem()
    s = sc.suggest_settings(pr, system.settings.h, episodes=system.episodes)
    amp = 0.5 * np.sqrt(np.trace(pr.Q) / pr.r)
    if system.u_min is not None:
        amp = np.minimum(amp, 0.125 * (system.u_max - system.u_min))
    assert s.exploration.amplitude == pytest.approx(float(amp.min()))
    assert s.control_every == max(1, round(DEFAULT_TIME_SCALE / 25 / s.h))   # 100 Hz
    assert s.exploration.every_episode == (system.episodes > 1)
    sc.SOLController(pr, s)                                        # accepted as is


def test_bounds_time_scale_and_overrides():
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, np.diag([3.0, 1.0]), 0.25)
    assert sc.suggest_settings(pr, 0.01).exploration.amplitude == pytest.approx(2.0)      # ½√(4/0.25)
    assert sc.suggest_settings(pr, 0.01, u_min=-1, u_max=1).exploration.amplitude == pytest.approx(0.25)
    assert sc.suggest_settings(pr, 0.01, u_min=-np.inf, u_max=np.inf).exploration.amplitude == pytest.approx(2.0)
    slow = sc.suggest_settings(pr, 0.01, time_scale=2.0)
    assert slow.exploration.time == pytest.approx(8.0) and slow.control_every == 8
    assert sc.suggest_settings(pr, 0.01, ridge=1e-4).identification.ridge == 1e-4
    for kw, match in (({"h": 0}, "h must"), ({"h": "fast"}, "h must"), ({"time_scale": -1.0}, "time_scale"),
                      ({"u_min": 1.0, "u_max": -1.0}, "u_min"), ({"episodes": 0}, "episodes")):
        args = {"h": 0.01, **kw}
        with pytest.raises(sc.ParameterError, match=match):
            sc.suggest_settings(pr, args.pop("h"), **args)
    with pytest.raises(sc.ParameterError, match="ridg"):
        sc.suggest_settings(pr, 0.01, ridgee=1.0)


def test_system_h_and_settings_must_agree():
    pend = get_system("pendulum")
    assert pend.h == pend.settings.h
    with pytest.raises(sc.ParameterError, match="h=0.01 .*settings.h=0.005"):
        dataclasses.replace(pend, h=0.01)
    fresh = dataclasses.replace(pend, h=0.01, settings=None)      # re-derived at the new h
    assert fresh.settings.h == 0.01 and fresh.settings.exploration.amplitude > 0


def test_without_exploration_a_learning_controller_refuses_to_start():
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, np.eye(2), 1.0)
    ctrl = sc.SOLController(pr, sc.SOLSettings())
    with pytest.raises(sc.ParameterError, match="exploration.amplitude=0.0.*suggest_settings"):
        ctrl.step([0.1, 0.0])
    sc.SOLController(pr, sc.suggest_settings(pr, 0.005)).step([0.1, 0.0])


def test_a_zoo_plant_is_regulated_with_the_suggested_settings():
    system = load_system(f"{ZOO[[p.stem for p in ZOO].index('van_der_pol')]}:system")
    assert isinstance(system, System)
    for seed in (0, 1):
        res, _, _ = run_learning(system, seed=seed)
        assert res["regulated"], (seed, res["final_state"])
