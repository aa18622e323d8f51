"""Lorenz and cartpole benchmarks: plant equations, identification, regulation, initial sets.

Fast by design (a few seconds): the full cartpole swing-up takes tens of seconds
per episode and is measured by ``solcasadi sweep cartpole`` instead; here the
cartpole gets shorter correctness checks of the same pipeline.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from solcasadi.runs import run_learning
from solcasadi.systems import SYSTEMS, get_system

A72 = np.sqrt(72.0)


# --- plant equations against independent numpy evaluations ---------------------------------

def lorenz_numpy(x, u):
    s, r, b = 10.0, 28.0, 8.0 / 3.0
    return np.array([s * (x[1] - x[0]) + u, -x[1] + x[0] * (r - x[2]), x[0] * x[1] - b * x[2]])


def cartpole_numpy(x, u):
    m, M, L, g = 0.1, 1.0, 0.8, 9.8
    th, w, _, v = x
    d = M + m * np.sin(th) ** 2
    return np.array([w,
                     (-u * np.cos(th) - m * L * w ** 2 * np.sin(th) * np.cos(th) + (M + m) * g * np.sin(th)) / (L * d),
                     v,
                     (u + m * np.sin(th) * (L * w ** 2 - g * np.cos(th))) / d])


@pytest.mark.parametrize("name, ref, n", [("lorenz", lorenz_numpy, 3), ("cartpole", cartpole_numpy, 4)])
def test_plant_matches_numpy(name, ref, n):
    f = get_system(name).f()
    rng = np.random.default_rng(7)
    for _ in range(50):
        x, u = rng.uniform(-10, 10, n), rng.uniform(-20, 20)
        np.testing.assert_allclose(np.asarray(f(x, [u])).ravel(), ref(x, u), rtol=1e-12, atol=1e-12)


def test_cartpole_conserves_energy_without_input():
    # Physical check independent of how the equations are written: with u = 0 the
    # pole-and-cart energy is constant (Lagrange's equations for angle-from-upright).
    m, M, L, g = 0.1, 1.0, 0.8, 9.8
    f = get_system("cartpole").f()

    def energy(x):
        th, w, _, v = x
        return 0.5 * (M + m) * v ** 2 + m * L * v * w * np.cos(th) + 0.5 * m * L ** 2 * w ** 2 + m * g * L * np.cos(th)

    x0 = np.array([np.pi - 0.3, 1.0, 0.0, -0.5])
    sol = solve_ivp(lambda t, x: np.asarray(f(x, [0.0])).ravel(), (0, 3), x0, rtol=1e-10, atol=1e-10)
    E = [energy(x) for x in sol.y.T]
    assert np.ptp(E) < 1e-7 * max(1.0, abs(E[0]))


def test_lorenz_reference_is_an_equilibrium():
    s = get_system("lorenz")
    np.testing.assert_allclose(s.x_ref, [-A72, -A72, 27.0])
    np.testing.assert_allclose(np.asarray(s.f()(s.x_ref, [0.0])).ravel(), 0.0, atol=1e-12)


# --- Lorenz: identification and regulation --------------------------------------------------

def _shifted_lorenz_xi(bases, m=1):
    """The true Lorenz in x̃ = x − x_ref as coefficients over [Φ, Φu], written out by hand."""
    names = list(bases.names)
    p = len(names)
    true = [{"x1": -10.0, "x2": 10.0, ("u", "1"): 1.0},
            {"x1": 1.0, "x2": -1.0, "x3": A72, "x1*x3": -1.0},
            {"x1": -A72, "x2": -A72, "x3": -8.0 / 3.0, "x1*x2": 1.0}]
    Xi = np.zeros((3, p * (1 + m)))
    for i, row in enumerate(true):
        for k, c in row.items():
            j = p + names.index(k[1]) if isinstance(k, tuple) else names.index(k)
            Xi[i, j] = c
    return Xi


def test_lorenz_exact_derivative_identifies_true_equations():
    res, ctrl, _ = run_learning("lorenz", seed=3, exact_derivative=True)
    Xi_true = _shifted_lorenz_xi(ctrl.problem.bases)
    Xi = ctrl.Xi
    nz = Xi_true != 0
    # every true term within 1e-3 relative ...
    np.testing.assert_allclose(Xi[nz], Xi_true[nz], rtol=1e-3)
    # ... and no spurious term at all
    assert np.all(Xi[~nz] == 0.0), f"spurious terms: {Xi[~nz][Xi[~nz] != 0]}"
    assert res["regulated"]


def test_lorenz_seeded_run_regulates():
    res, _, traj = run_learning("lorenz", seed=0)
    s = get_system("lorenz")
    assert res["regulated"] and res["episodes_used"] == 1
    assert np.linalg.norm(traj.x[-1] - s.x_ref) < s.tolerance
    assert res["time_to_regulate"] < s.duration - 1.0


def test_cli_run_lorenz_json():
    out = subprocess.run([sys.executable, "-m", "solcasadi.cli", "run", "lorenz", "--seed", "1", "--json"],
                         capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert res["system"] == "lorenz" and res["episodes_used"] == 1 and res["regulated"]
    assert len(res["identified"]) == 3


# --- cartpole: initial set, bounds, unwrapped angle, identification ------------------------

@pytest.mark.parametrize("name", ["lorenz", "cartpole"])
def test_registry_builds_the_named_system(name):
    """get_system returns the system of that name, with plant, bases and settings of its dimensions."""
    s = get_system(name)
    assert s.name == name and name in SYSTEMS
    pr = s.problem()
    assert (pr.n, pr.m) == (s.n, s.m) and pr.x_ref.shape == (s.n,)
    x0 = s.sample_x0(0)
    assert x0.shape == (s.n,) and np.all(x0 >= s.initial_low) and np.all(x0 <= s.initial_high)
    xn, _ = s.plant().advance(x0, np.zeros(s.m), 0.0, s.settings.h)
    assert xn.shape == (s.n,) and np.all(np.isfinite(xn)) and not np.array_equal(xn, x0)


def test_cartpole_initial_set_covers_both_sides():
    s = get_system("cartpole")
    x0s = np.array([s.sample_x0(k) for k in range(20)])
    assert np.all(np.abs(np.abs(x0s[:, 0]) - np.pi) <= 0.2)
    assert np.all(x0s[0::2, 0] > 0) and np.all(x0s[1::2, 0] < 0)
    np.testing.assert_array_equal(x0s[:, 1:], 0.0)
    np.testing.assert_array_equal(s.sample_x0(5), s.sample_x0(5))


def test_cartpole_short_run_respects_bounds_and_learns_kinematics():
    # 3 s from hanging on the −π side: the input stays within |u| <= 50, the angle
    # is not wrapped (it starts near −π and is recorded as such), and the kinematic
    # rows ẋ1 = x2, ẋ3 = x4 are identified from the finite differences.
    s = get_system("cartpole")
    res, ctrl, traj = run_learning(s, seed=1, episodes=1, duration=3.0)
    assert traj.x[0, 0] < -np.pi + 0.2
    assert np.abs(traj.u).max() <= 50.0 + 1e-12
    names = list(ctrl.problem.bases.names)
    Xi = ctrl.Xi
    for row, target in ((0, "x2"), (2, "x4")):
        j = names.index(target)
        assert abs(Xi[row, j] - 1.0) < 1e-2
        others = np.delete(Xi[row], j)
        assert np.abs(others).max() < 0.05
