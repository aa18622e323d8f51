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


def test_the_zoo_spans_time_scales_from_milliseconds_to_minutes_without_a_time_scale_given():
    systems = [load_system(f"{p}:system") for p in ZOO]
    assert len(systems) >= 10
    assert any(s.m >= 2 for s in systems)
    assert any(s.u_min is not None and np.all(np.isfinite(s.u_min)) for s in systems)
    assert all(s.time_scale is None for s in systems)
    taus = [s.estimated_time_scale() for s in systems]
    assert min(taus) < 2e-3 and max(taus) > 60.0           # the DC motor's 0.9 ms, the CSTR's 71 s


@pytest.mark.parametrize("path", ZOO, ids=[p.stem for p in ZOO])
def test_a_zoo_plant_without_settings_gets_the_suggested_ones(path):
    system = load_system(f"{path}:system")
    pr = system.problem()
    s = system.settings
    tau = system.estimated_time_scale()
    expected = sc.suggest_settings(pr, system.h, time_scale=tau, episodes=system.episodes,
                                   initial_deviation=system.initial_deviation())
    assert s == expected
    assert system.h == (tau / 50 if path.stem != "gym_pendulum" else 0.05)    # τ/50 unless the file sets h
    assert s.exploration.f_max <= 0.25 / s.h + 1e-12                           # at most 4 samples a period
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
    assert s.control_every == max(1, round(DEFAULT_TIME_SCALE / 25 / s.h))   # 100 Hz
    assert (s.exploration.f_min, s.exploration.f_max) == pytest.approx((0.2, 5.0))   # the 0.25 s band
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


def test_time_scale_from_the_linearisation():
    # the paper's pendulum: open-loop modes +3.96 and -4.96/s; LQR closed-loop poles 1.14 and 28.9/s,
    # natural frequency sqrt(1.14 * 28.9) = 5.74/s, the faster of the two rates
    assert get_system("pendulum").estimated_time_scale() == pytest.approx(1 / 5.74, rel=2e-3)
    # an integrator chain has no open-loop mode: the LQR loop sets τ (double integrator, Q = I, R = 1:
    # poles of s² + √3 s + 1, natural frequency 1)
    assert sc.suggest.time_scale_of([[0, 1], [0, 0]], [[0], [1]], np.eye(2), [1.0]) == pytest.approx(1.0)
    # a pair the input cannot move: the open-loop mode alone
    assert sc.suggest.time_scale_of([[-4.0, 0], [0, -2.0]], [[0], [0]], np.eye(2), [1.0]) == pytest.approx(0.25)
    maglev = load_system(f"{ZOO[[p.stem for p in ZOO].index('magnetic_levitation')]}:system")
    assert maglev.time_scale is None and maglev.estimated_time_scale() < 0.023    # faster than its 23 ms mode
    assert maglev.h == pytest.approx(maglev.estimated_time_scale() / 50)


def test_exploration_band_floor_and_threshold_follow_the_time_scale():
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, np.diag([4.0, 1.0]), 0.25)
    fast, slow = sc.suggest_settings(pr, 1e-4, time_scale=0.01), sc.suggest_settings(pr, 1.0, time_scale=100.0)
    assert (fast.exploration.f_min, fast.exploration.f_max) == pytest.approx((5.0, 125.0))
    assert fast.identification.admit_floor == pytest.approx(0.1 * np.sqrt(1 / 4 + 1) / 0.01)
    assert fast.identification.threshold == 0.05                # never raised above the benchmarks' λ
    assert slow.identification.threshold == pytest.approx(0.05 * 0.25 / 100)
    assert slow.exploration.f_max == pytest.approx(0.0125)
    top = sc.suggest_settings(pr, 0.1, time_scale=0.25)         # 1/(4h) = 2.5 Hz caps the 5 Hz top
    assert top.exploration.f_max == pytest.approx(2.5)
    # the peak follows the typical initial deviation d: R (2a)² = dᵀQd, at most tr Q
    small = sc.suggest_settings(pr, 0.01, initial_deviation=[0.1, 0.0])
    assert small.exploration.amplitude == pytest.approx(0.5 * np.sqrt(4.0 * 0.01 / 0.25))
    big = sc.suggest_settings(pr, 0.01, initial_deviation=[10.0, 10.0])
    assert big.exploration.amplitude == pytest.approx(0.5 * np.sqrt(5.0 / 0.25))
    with pytest.raises(sc.ParameterError, match="initial_deviation"):
        sc.suggest_settings(pr, 0.01, initial_deviation=[np.nan, 0.0])


def test_a_controller_reports_the_time_scale_of_its_model():
    res, ctrl, _ = run_learning("pendulum", seed=0)
    assert res["controller"]["identified_time_scale"] == pytest.approx(
        get_system("pendulum").estimated_time_scale(), rel=0.01)
    fresh = sc.SOLController(ctrl.problem, ctrl.settings)
    assert fresh.summary()["identified_time_scale"] is None       # no model yet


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


def test_a_fast_unstable_plant_learns_in_its_first_episode_without_a_time_scale():
    maglev = load_system(f"{ZOO[[p.stem for p in ZOO].index('magnetic_levitation')]}:system")
    res, _, _ = run_learning(maglev, seed=0)
    assert res["regulated"] and res["episodes_used"] == 1, res["diagnosis"]
    assert res["diagnosis"] is None


def test_a_zoo_plant_is_regulated_with_the_suggested_settings():
    system = load_system(f"{ZOO[[p.stem for p in ZOO].index('van_der_pol')]}:system")
    assert isinstance(system, System)
    for seed in (0, 1):
        res, _, _ = run_learning(system, seed=seed)
        assert res["regulated"], (seed, res["final_state"])
