"""Save/load, C header, casadi/python-control export, LaTeX."""

import re
import shutil
import subprocess

import casadi as ca
import control
import numpy as np
import pytest

from solcasadi import SolcasadiError
from solcasadi import io as sio
from solcasadi import interop
from solcasadi.experiments.runner import run_frozen, run_learning
from solcasadi.systems import get_system

PEND = get_system("pendulum")


@pytest.fixture(scope="module")
def learned():
    res, ctrl, tr = run_learning(PEND, seed=0)
    assert res["regulated"]
    return ctrl


def test_save_load_round_trip_and_frozen_run_is_identical(learned, tmp_path):
    path = sio.save(learned, tmp_path / "pend")
    assert path.endswith(".npz")
    c2 = sio.load(path, frozen=True)
    np.testing.assert_array_equal(c2.Xi, learned.Xi)
    np.testing.assert_array_equal(c2.P, learned.P)
    assert c2.problem.bases.names == learned.problem.bases.names
    assert c2.settings == learned.settings
    np.testing.assert_allclose(c2.identifier.db.G, learned.identifier.db.G, rtol=1e-12, atol=1e-12)
    a, ta = run_frozen(PEND, learned, [1.0, 0.5])
    b, tb = run_frozen(PEND, c2, [1.0, 0.5])
    assert a["regulated"] and b["regulated"]
    np.testing.assert_array_equal(ta.x, tb.x)


def test_loaded_controller_resumes_learning_exactly(tmp_path):
    _, c1, _ = run_learning(PEND, seed=1, duration=0.5)
    c2 = sio.load(sio.save(c1, tmp_path / "mid.npz"))
    assert c2.learning and c2.adapt_P
    c1.reset_episode()
    c2.reset_episode()
    rng = np.random.default_rng(0)
    for _ in range(60):
        x = rng.uniform(-1, 1, 2)
        np.testing.assert_array_equal(c1.step(x), c2.step(x))
    np.testing.assert_array_equal(c1.Xi, c2.Xi)
    np.testing.assert_array_equal(c1.P, c2.P)
    assert c1.identifier.db.total_added == c2.identifier.db.total_added


@pytest.mark.parametrize("later", [None, 0.5])
def test_resume_is_exact_with_noise_options_and_episode_exploration(tmp_path, later):
    """admit_noise's noise estimate and the episode counter (explore_episodes picks each episode's
    multisine by it) travel in the file, so a resumed controller continues as the original
    (also with a later episodes' exploration peak of its own)."""
    from solcasadi.experiments.robustness import noise_settings
    s = noise_settings(PEND).with_(explore_episodes=True, explore_time=2.0, explore_amplitude_later=later)
    _, c1, _ = run_learning(PEND, seed=1, duration=0.6, settings=s)
    c1.reset_episode()
    rng = np.random.default_rng(3)
    for _ in range(30):
        c1.step(rng.uniform(-1, 1, 2))
    c2 = sio.load(sio.save(c1, tmp_path / "noisy.npz"))
    assert c2._d2_n == c1._d2_n > 0
    c1.reset_episode()
    c2.reset_episode()
    assert c1._episode == c2._episode == 2
    assert c2.settings == c1.settings
    np.testing.assert_array_equal(c2.explore.amplitude, s.later_explore_amplitude)
    for _ in range(60):
        x = rng.uniform(-1, 1, 2)
        np.testing.assert_array_equal(c1.step(x), c2.step(x))
    np.testing.assert_array_equal(c1.P, c2.P)


def test_save_between_episodes_restores_that_episodes_exploration(tmp_path):
    """Saved after reset_episode() and before the new episode's first step, the loaded
    controller explores with that episode's multisine, not episode 1's."""
    s = PEND.settings.with_(explore_episodes=True, explore_amplitude=1.0, explore_time=2.0,
                            explore_amplitude_later=0.5)
    _, c1, _ = run_learning(PEND, seed=1, duration=0.3, settings=s)
    c1.reset_episode()
    c2 = sio.load(sio.save(c1, tmp_path / "between.npz"))
    assert c2._episode == c1._episode == 1
    np.testing.assert_array_equal(c2.explore.phases, c1.explore.phases)
    np.testing.assert_array_equal(c2.explore.amplitude, [0.5])
    for t in (0.0, 0.1, 1.3):
        np.testing.assert_array_equal(c2.explore(t), c1.explore(t))


def test_custom_basis_survives_serialisation(tmp_path):
    from solcasadi import SOLController, SOLProblem
    from solcasadi import bases as B
    x = B.state(2)
    b = B.constant(2) + B.linear(2) + B.custom([x[0] * ca.cos(x[1])], ["x1*cos(x2)"])
    c = SOLController(SOLProblem(b, 1, np.eye(2), 1.0, u_min=-3, u_max=3))
    c2 = sio.load(sio.save(c, tmp_path / "c.npz"))
    v = [0.3, -0.7]
    np.testing.assert_allclose(np.asarray(c2.problem.phi(v)), np.asarray(c.problem.phi(v)))
    np.testing.assert_array_equal(c2.problem.u_max, [3.0])


def test_load_rejects_foreign_files(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, a=np.zeros(2))
    with pytest.raises(SolcasadiError, match="not a solcasadi controller"):
        sio.load(p)


def test_c_header_layout_round_trips(learned, tmp_path):
    h = sio.export_c_header(learned, tmp_path / "w.h")
    text = open(h).read()
    def arr(name):
        m = re.search(rf"{name}\[(\d+)\] = \{{([^}}]*)\}}", text)
        return int(m.group(1)), np.array([float(v) for v in m.group(2).split(",")])
    nxi, xi = arr("SOL_XI")
    npm, pm = arr("SOL_PMAT")
    assert nxi == learned.Xi.size and npm == learned.P.size
    np.testing.assert_array_equal(xi.reshape(learned.Xi.shape), learned.Xi)   # row-major, exact digits
    np.testing.assert_array_equal(pm.reshape(learned.P.shape), learned.P)
    if shutil.which("gcc") is None:
        pytest.skip("no gcc to compile the header")
    src = tmp_path / "t.c"
    src.write_text('#include <stdio.h>\n#include "w.h"\nint main(void){double s=0;'
                   'for(int i=0;i<SOL_N*SOL_K;i++) s+=SOL_XI[i]*(i+1);'
                   'printf("%.17g %d %d\\n", s, SOL_P, SOL_U_MAX[0] > 1e300);return 0;}\n')
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-o", str(tmp_path / "t"), str(src)], check=True,
                   cwd=tmp_path)
    out = subprocess.run([str(tmp_path / "t")], capture_output=True, text=True, check=True).stdout.split()
    assert float(out[0]) == pytest.approx(float(learned.Xi.ravel() @ np.arange(1, learned.Xi.size + 1)), rel=1e-14)
    assert out[1:] == [str(learned.problem.p), "1"]


def test_casadi_model_function_matches_the_model(learned):
    f = interop.model_function(learned)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, u = rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 1)
        th = np.asarray(learned.problem.theta(x - learned.problem.x_ref, u)).ravel()
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), learned.Xi @ th, rtol=1e-12, atol=1e-12)
        # and the learned model is the pendulum (true plant) to 0.1 %
        np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), np.asarray(PEND.f()(x, u)).ravel(), rtol=2e-3, atol=2e-3)
    k = interop.control_function(learned)
    x = np.array([0.4, -0.3])
    np.testing.assert_allclose(float(k(x)), float(learned.problem.control(x, learned.P, learned.Xi)), rtol=1e-12)
    V = interop.value_function_casadi(learned)
    assert float(V(x)) == pytest.approx(float(learned.problem.value(x, learned.P)))


def test_python_control_model_and_closed_loop(learned):
    sysm = interop.model_iosys(learned)
    lin = control.linearize(sysm, [0, 0], [0])
    np.testing.assert_allclose(lin.A, [[0, -1], [-19.6, -1]], rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(lin.B, [[0], [40]], rtol=2e-3, atol=2e-3)
    cl = interop.closed_loop_iosys(learned, plant=PEND.f())
    T = np.linspace(0, 10, 1001)
    r = control.input_output_response(cl, T, 0, X0=[1.0, 0.5])
    assert r.outputs.shape == (3, T.size)
    assert np.linalg.norm(r.states[:, -1]) < 1e-3                 # the continuous loop regulates
    assert np.all(np.linalg.eigvals(control.linearize(cl, [0, 0], [0]).A).real < 0)
    with pytest.raises(SolcasadiError, match="plant"):
        interop.closed_loop_iosys(learned, plant=lambda x, u: x)


def test_latex_uses_the_papers_format(learned):
    eqs = learned.equations(latex=True)
    assert eqs[1].startswith("\\dot{x}_{2} = -1.000x_{2} - 19.600\\sin(x_{1}) + ")
    assert re.fullmatch(r".*\+ (39\.99\d|40\.00\d)u", eqs[1])
    v = learned.value_function(latex=True)
    assert "\\sin^{2}(x_{1})" in v and "x_{1}^{2}" in v and "*" not in v
    assert all(len(m) == 3 for m in re.findall(r"\d+\.(\d+)", v))   # three decimals, as in the paper
    block = interop.latex(learned)
    assert block.startswith("\\begin{aligned}") and block.count("&=") == 3
