"""Honest results: a run that is not regulated (it fell out of D, or never settled) keeps its measured
cost but marks it not comparable, and every ratio with it on either side is None / n/c."""

import json

import casadi as ca
import numpy as np
import pytest

from solcasadi import System
from solcasadi import bases as B
from solcasadi.cli import main
from solcasadi.experiments import reproduce as R
from solcasadi.runs import (compare_lqr, cost_ratio, run_closed_loop, summarize_sweep,
                                          trajectory_summary)
from solcasadi.lqr import LQRController
from conftest import flat_settings


def _inverted():
    """ẋ1 = x2, ẋ2 = 9.81 sin x1 − 0.5 x2 + 2u: falls without control."""
    return System(
        name="inverted", n=2, m=1,
        dynamics=lambda x, u: ca.vertcat(x[1], 9.81 * ca.sin(x[0]) - 0.5 * x[1] + 2.0 * u[0]),
        make_bases=lambda: B.constant(2) + B.linear(2) + B.sin(2, [0]),
        Q=np.eye(2), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(2),
        initial_low=np.array([-0.5, -0.5]), initial_high=np.array([0.5, 0.5]),
        domain_low=np.array([-3.2, -10.0]), domain_high=np.array([3.2, 10.0]),
        tolerance=0.05, duration=6.0,
        settings=flat_settings(h=0.005, control_every=2, threshold=0.05, capacity=200, min_samples=20,
                             derivative="midpoint", explore_amplitude=0.5, explore_time=1.0))


@pytest.fixture(scope="module")
def system():
    return _inverted()


def test_a_run_that_falls_is_not_comparable_and_gives_no_ratio(system):
    fell = trajectory_summary(system, run_closed_loop(system, LQRController(np.zeros((1, 2)), np.zeros(2)), [0.3, 0.0]))
    held = trajectory_summary(system, run_closed_loop(system, system.lqr(), [0.3, 0.0]))
    assert fell["stop"] == "domain" and not fell["regulated"] and not fell["cost_comparable"]
    assert fell["duration"] < system.duration and fell["cost"] > 0      # the truncated cost, as measured
    assert held["regulated"] and held["cost_comparable"]
    assert cost_ratio(fell, held) is None and cost_ratio(held, fell) is None
    assert cost_ratio(held, held) == 1.0


def test_compare_lqr_of_runs_not_regulated_has_null_ratios(system, capsys):
    res, _ = compare_lqr(system, [0.3, 0.0], seed=0, duration=0.5)     # too short to be regulated
    assert not res["sol"]["cost_comparable"] and not res["lqr"]["cost_comparable"]
    assert res["cost_ratio_vs_lqr"] is None and res["online_cost_ratio_vs_lqr"] is None
    assert main(["compare-lqr", "pendulum", "--x0", "3.27", "1.92", "--duration", "0.5", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["cost_ratio_vs_lqr"] is None and js["sol"]["cost_comparable"] is False
    assert main(["compare-lqr", "pendulum", "--x0", "3.27", "1.92", "--duration", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "J_SOL/J_LQR = n/c (learned), n/c (online trial)" in text and "(n/c)" in text


def test_sweep_ratio_only_over_seeds_where_both_are_comparable(capsys):
    rows = [{"seed": 0, "regulated": True, "time_to_regulate": 1.0, "cost": 2.0, "cost_comparable": True,
             "lqr_cost": 1.0, "lqr_regulated": True, "lqr_cost_comparable": True, "cost_ratio_vs_lqr": 2.0,
             "episodes_used": 1, "peak_abs_u": 1.0},
            {"seed": 1, "regulated": False, "time_to_regulate": None, "cost": 0.01, "cost_comparable": False,
             "lqr_cost": 1.0, "lqr_regulated": True, "lqr_cost_comparable": True, "cost_ratio_vs_lqr": None,
             "episodes_used": 1, "peak_abs_u": 1.0}]
    s = summarize_sweep("x", rows, 1.0, 1)
    assert s["median_cost_ratio_vs_lqr"] == 2.0 and s["cost_ratio_seeds"] == 1    # the 0.01 is left out
    assert main(["sweep", "pendulum", "--seeds", "1", "--duration", "0.5", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "median cost J_SOL/J_LQR n/c (no seed where both are regulated)" in out


def _bench(sol_cost, sol_ok):
    run = {"cost": 1.5, "cost_comparable": True, "regulated": True}
    return {"x0": [0.1, 0.2], "regulated": sol_ok, "time_to_regulate": 1.0 if sol_ok else None,
            "episodes_used": 10, "cost": sol_cost, "cost_comparable": sol_ok, "peak_abs_u": 3.0,
            "learned": {"cost": 0.0571, "cost_comparable": False, "regulated": False}, "lqr": dict(run),
            "optimum": {"cost": 1.0, "success": True, "status": "Solve_Succeeded"},
            "identified": [], "figures": []}


def test_reproduce_marks_costs_that_are_not_comparable():
    b = R._with_ratios(_bench(1254.0, False))
    assert b["ratios"] == {"sol_online": None, "sol_learned": None, "lqr": 1.5}
    assert b["optimum_below_controllers"] is True          # judged on the LQR cost only
    md = R._markdown({"systems": ["lorenz"], "seed": 0, "workers": 1, "wall_time": 1.0,
                      "benchmarks": {"lorenz": b}, "lqr_comparison": [], "table1": []}, ".")
    row = next(ln for ln in md.splitlines() if ln.startswith("| lorenz"))
    assert "1254.0000 (n/c)" in row and "0.0571 (n/c)" in row and "| n/c, n/c | 1.500 |" in row
    assert "1254.0000 |" not in row and "0.057 |" not in row
    c = R._compare_ratios({"system": "pendulum", "x0": [3.27, 1.92],
                           "sol": {"cost": 0.05, "cost_comparable": False},
                           "sol_online": {"cost": 14.0, "cost_comparable": True},
                           "lqr": {"cost": 12.0, "cost_comparable": True},
                           "optimum": {"cost": 10.0, "success": True}, "optimum_hold1": {"cost": 9.0, "success": True}})
    assert c["ratios"]["sol"] is None and c["ratios"]["sol_online"] == pytest.approx(1.4)
    assert c["earlier"]["J*"] == 10.82
