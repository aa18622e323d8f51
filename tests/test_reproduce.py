"""J* by multiple shooting, Table 1, animations and ``solcasadi reproduce`` (pendulum only)."""

from __future__ import annotations

import json
import math
import os

import casadi as ca
import control
import numpy as np
import pytest

from solcasadi import bases as Bs
from solcasadi.animate import animate
from solcasadi.cli import main
from solcasadi.exceptions import ParameterError
from solcasadi.experiments.optimum import optimal_cost
from solcasadi.simulate import Trajectory
from solcasadi.systems.base import System
from solcasadi.experiments.table1 import (PAPER_TABLE1, table1_markdown, table1_run, term_key,
                              to_original_coordinates, true_coefficients, value_hessian)
from conftest import flat_settings

A_LIN = np.array([[0.0, 1.0], [2.0, -0.5]])     # unstable (eigenvalue +1.19), controllable
B_LIN = np.array([[0.0], [1.0]])


def _linear_system(h: float, T: float = 8.0) -> System:
    return System(
        name="linear", n=2, m=1,
        dynamics=lambda x, u: ca.mtimes(ca.DM(A_LIN), x) + ca.mtimes(ca.DM(B_LIN), u),
        make_bases=lambda: Bs.linear(2), Q=np.diag([1.0, 1.0]), R=np.array([0.5]), gamma=0.1,
        x_ref=np.zeros(2), initial_low=-np.ones(2), initial_high=np.ones(2),
        domain_low=np.full(2, -100.0), domain_high=np.full(2, 100.0), tolerance=0.05, duration=T,
        settings=flat_settings(h=h, control_every=1, min_samples=10, capacity=100))


def _discrete_lqr_cost(system: System, x0, h: float):
    """x0'Sx0 of the infinite-horizon discounted problem on the simulator's own maps, by control.dlqr.

    The RK4 plant step of a linear plant is linear, x⁺ = A_d x + B_d u, and its RK4
    cost increment is e^{−γ t_k} z'Mz with z = [x; u] (cross terms included);
    with β = e^{−γh} the discount is absorbed by √β A_d, √β B_d.
    """
    plant = system.plant()
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    xn, dJ = plant.step(x, u, 0.0, h)
    z = ca.vertcat(x, u)
    jac = ca.Function("j", [x, u], [ca.jacobian(xn, x), ca.jacobian(xn, u), ca.hessian(dJ, z)[0]])
    Ad, Bd, H = (np.asarray(v) for v in jac(np.zeros(2), np.zeros(1)))
    M = H / 2
    beta = math.exp(-system.gamma * h)
    _, S, _ = control.dlqr(math.sqrt(beta) * Ad, math.sqrt(beta) * Bd, M[:2, :2], M[2:, 2:], M[:2, 2:])
    return float(x0 @ S @ x0), S, beta


def test_jstar_linear_matches_discrete_and_continuous_lqr():
    x0 = np.array([1.0, -0.5])
    rel_c = {}
    for h in (0.02, 0.01):
        system = _linear_system(h)
        r = optimal_cost(system, x0)
        assert r.success, r.status
        Jd, S, beta = _discrete_lqr_cost(system, x0, h)
        # Finite horizon T with zero terminal cost: 0 <= J_inf − J*_T <= β^N x_T'Sx_T
        # (the infinite-horizon optimum is at most J*_T plus the cost-to-go from its end state).
        N = int(round(system.duration / h))
        xT = r.trajectory.x[-1]
        tail = beta ** N * float(xT @ S @ xT)
        assert -1e-9 * Jd <= Jd - r.cost <= tail + 1e-9 * Jd
        # the returned trajectory is the plant's: every sample follows from the previous one
        tr, plant = r.trajectory, system.plant()
        assert len(tr.t) == N + 1 and abs(tr.J[-1] - r.cost) <= 1e-9 * r.cost
        nxt = np.array([plant.step(tr.x[k], tr.u[k], tr.t[k], h)[0].full().ravel() for k in range(N)])
        assert np.abs(nxt - tr.x[1:]).max() < 1e-7
        # Continuous LQR (python-control on A − γ/2 I): the hold of h restricts u to a
        # piecewise-constant input; at a smooth optimum that loss is second order in h
        # (its first variation vanishes) and RK4 adds O(h⁴), so the gap shrinks ~4× per halving.
        _, P, _ = control.lqr(A_LIN - 0.5 * system.gamma * np.eye(2), B_LIN, np.diag([1.0, 1.0]), 0.5)
        Jc = float(x0 @ P @ x0)
        rel_c[h] = (r.cost - Jc) / Jc
    assert 0 < rel_c[0.01] < 1e-4
    assert 3.0 < rel_c[0.02] / rel_c[0.01] < 5.0


def test_jstar_rejects_bad_x0():
    with pytest.raises(ParameterError, match="x0"):
        optimal_cost("pendulum", [1.0, 2.0, 3.0])


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    rc = main(["reproduce", "--out", str(out), "--systems", "pendulum", "--workers", "1", "--json"])
    assert rc == 0
    with open(out / "summary.json") as fh:
        return out, json.load(fh)


def test_reproduce_pendulum_writes_summary_and_figures(reproduced):
    out, s = reproduced
    md = (out / "summary.md").read_text()
    assert "J_SOL/J*" in md and "## Table 1" in md and "## LQR comparison" in md
    assert s["systems"] == ["pendulum"]
    for name in ("pendulum_states.png", "pendulum_vpe.png", "pendulum_vs_lqr_optimum.png",
                 "pendulum_compare_lqr_3.27_1.92.png", "pendulum_online_trial_vpe_-0.51_-1.18.png"):
        assert (out / "figures" / name).stat().st_size > 1000, name
        assert f"figures/{name}" in md
    assert os.path.exists(out / "table1.md")


def test_jstar_pendulum_is_below_lqr_and_sol(reproduced):
    _, s = reproduced
    rows = {tuple(r["x0"]): r for r in s["lqr_comparison"]}
    assert set(rows) == {(-0.51, -1.18), (3.27, 1.92)}
    for r in rows.values():
        opt, opt1 = r["optimum"], r["optimum_hold1"]
        assert opt["success"] and opt["status"] == "Solve_Succeeded"
        assert opt1["success"] and opt1["status"] == "Solve_Succeeded"
        # J* (SOL's hold) bounds the SOL runs; J*₁ (per-sample hold, a superset) bounds LQR and J*.
        assert opt["cost"] <= r["sol"]["cost"] and opt["cost"] <= r["sol_online"]["cost"]
        assert opt1["cost"] <= r["lqr"]["cost"] and opt1["cost"] <= opt["cost"] * (1 + 1e-9)
    hard = rows[(3.27, 1.92)]
    # the target for the learned controller
    assert hard["ratios"]["sol"] <= 1.02
    b = s["benchmarks"]["pendulum"]
    assert b["optimum"]["success"] and b["optimum_below_controllers"]


def test_table1_markdown_has_paper_and_our_numbers():
    runs = [table1_run("pendulum", "exact")]
    md, comps = table1_markdown(runs)
    for paper in ("-19.600", "40.000", "1.974", "-2.200", "1.548"):
        assert paper in md
    ours = comps[0]
    v_ours = [o for _, p, o, _ in ours["value_rows"] if p is not None]
    for o in v_ours:
        assert f"{o:.3f}" in md
    # exact ẋ identifies the true pendulum (it is in the span of Θ)
    assert ours["model_max_abs_err_vs_true"] < 1e-6
    assert ours["model_max_rel"] < 1e-6


def test_term_keys_match_reordered_names():
    assert term_key("x2*x1") == term_key("x1*x2")
    assert term_key("sin(x1)^2") == term_key("sin(x1)*sin(x1)")
    assert term_key("x1^2*x2*x3") == term_key("x3*x1*x2*x1")
    assert term_key("sin(x1)*u") != term_key("sin(x1)")


def test_value_hessian_of_a_quadratic():
    S = value_hessian([(2.0, "x1^2"), (-0.5, "x1*x2"), (1.0, "sin(x1)^2"), (3.0, "x2^2")], 2)
    np.testing.assert_allclose(S, [[3.0, -0.25], [-0.25, 3.0]], atol=1e-12)


def _fake_lorenz() -> System:
    s72 = math.sqrt(72.0)

    def f(x, u):
        return ca.vertcat(10 * (x[1] - x[0]) + u[0], -x[1] + x[0] * (28 - x[2]), x[0] * x[1] - 8 / 3 * x[2])
    return System(name="lorenz", n=3, m=1, dynamics=f,
                  make_bases=lambda: Bs.constant(3) + Bs.monomials(3, (1, 2, 3)) + Bs.cross(3, 2),
                  Q=np.diag([160.0, 160.0, 12.0]), R=np.array([1.0]), gamma=0.1,
                  x_ref=np.array([-s72, -s72, 27.0]), initial_low=np.full(3, -40.0),
                  initial_high=np.full(3, 40.0), domain_low=np.full(3, -100.0),
                  domain_high=np.full(3, 100.0), tolerance=0.5, duration=10.0)


def test_coordinates_of_the_lorenz_columns():
    """The paper's Lorenz exact column is in original coordinates, the difference column in x − x_ref."""
    system = _fake_lorenz()
    pr = system.problem()
    xi_shift, r1 = true_coefficients(system, "shifted")
    xi_orig, r2 = true_coefficients(system, "original")
    assert r1 < 1e-10 and r2 < 1e-10
    back, r3 = to_original_coordinates(system, xi_shift)
    assert r3 < 1e-10
    np.testing.assert_allclose(back, xi_orig, atol=1e-8)
    from solcasadi.readable import equation_terms

    def terms(Xi):
        return [{term_key(n): c for c, n in eq if abs(c) > 1e-8} for eq in equation_terms(pr.bases, 1, Xi)]
    for col, xi in (("exact", xi_orig), ("difference", xi_shift)):
        paper = [{term_key(n): c for n, c in eq.items()} for eq in PAPER_TABLE1["lorenz"][col]["model"]]
        ours = terms(xi)
        for i in range(3):
            assert set(paper[i]) == set(ours[i]), (col, i)
            if col == "exact":          # the paper prints the true model to 3 decimals
                for k in paper[i]:
                    assert abs(paper[i][k] - ours[i][k]) <= 5e-4
    # the shift puts ±√72 (the paper's 8.483) on the linear terms
    assert abs(terms(xi_shift)[2][term_key("x1")] + math.sqrt(72)) < 1e-8


def test_animation_writes_requested_frames(tmp_path):
    from PIL import Image
    t = np.linspace(0, 2, 101)
    x = np.c_[np.pi * np.cos(t), np.zeros_like(t), np.sin(t), np.zeros_like(t)]
    tr = Trajectory(t=t, x=x, u=np.zeros((100, 1)), J=np.zeros(101))
    p = animate("cartpole", tr, str(tmp_path / "c.gif"), frames=12)
    with Image.open(p) as im:
        assert im.n_frames == 12
    x6 = np.c_[np.sin(t), 0.1 * t, -0.1 * t, np.zeros((101, 3))]
    p = animate("double_pendulum", Trajectory(t=t, x=x6, u=np.zeros((100, 1)), J=np.zeros(101)),
                str(tmp_path / "d.gif"), frames=5)
    with Image.open(p) as im:
        assert im.n_frames == 5
    with pytest.raises(ParameterError, match="no animation geometry"):
        animate("lorenz", tr, str(tmp_path / "l.gif"))


def test_optimum_trajectory_follows_the_plant_with_a_hold():
    system = _linear_system(0.01, T=2.0)
    r = optimal_cost(system, [1.0, -0.5], hold=3)      # 200 samples: 66 intervals of 3 and one of 2
    assert r.success
    tr, plant = r.trajectory, system.plant()
    assert len(tr.u) == 200 and np.all(tr.u[0:3] == tr.u[0]) and np.all(tr.u[198:] == tr.u[198])
    nxt = np.array([plant.step(tr.x[k], tr.u[k], tr.t[k], 0.01)[0].full().ravel() for k in range(200)])
    assert np.abs(nxt - tr.x[1:]).max() < 1e-7
    assert abs(tr.J[-1] - r.cost) <= 1e-9 * r.cost
