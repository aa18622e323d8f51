"""Save/load, C header, casadi/python-control export, LaTeX."""

import os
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
from solcasadi.runs import run_frozen, run_learning
from solcasadi.systems import get_system
from conftest import flat_settings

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


def test_a_warm_start_under_way_goes_on_after_load(tmp_path):
    """The six-state chain's warm start takes two control updates (pupdate.warm_chunk); saved
    between them, the loaded controller finishes it as the saved one does."""
    from solcasadi import SOLController
    from solcasadi.systems import load_system
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sy = load_system(os.path.join(root, "examples", "systems", "coupled_pendulums.py") + ":system")
    pr, st, plant = sy.problem(), sy.settings, sy.plant()
    c1 = SOLController(pr, st)
    x = np.array(sy.sample_x0(0), float)
    for k in range(400):
        u = c1.step(x)
        x = np.asarray(plant.step(x, u, k * st.h, st.h)[0]).ravel()
        if c1._warm_pending and c1._warm_progress[1] > 0:
            break
    assert c1._warm_pending and 0 < c1._warm_progress[1] < 50
    c2 = sio.load(sio.save(c1, tmp_path / "warm.npz"))
    assert c2._warm_pending and c2._warm_progress == c1._warm_progress
    c1.reset_episode()
    c2.reset_episode()
    for k in range(6):
        np.testing.assert_array_equal(c1.step(x), c2.step(x))
    assert not c1._warm_pending and not c2._warm_pending
    assert c1.stats.extra["warm_starts"] == c2.stats.extra["warm_starts"] == 1
    np.testing.assert_array_equal(c1.P, c2.P)


def test_resume_is_exact_with_noise_options_and_episode_exploration(tmp_path):
    """admit_noise's noise estimate and the episode counter (explore_episodes picks each episode's
    multisine by it) travel in the file, so a resumed controller continues as the original."""
    from solcasadi.robustness import noise_settings
    s = noise_settings(PEND).with_(explore_episodes=True, explore_time=2.0)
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
    np.testing.assert_array_equal(c2.explore.phases, c1.explore.phases)
    for _ in range(60):
        x = rng.uniform(-1, 1, 2)
        np.testing.assert_array_equal(c1.step(x), c2.step(x))
    np.testing.assert_array_equal(c1.P, c2.P)


def test_save_between_episodes_restores_that_episodes_exploration(tmp_path):
    """Saved after reset_episode() and before the new episode's first step, the loaded
    controller explores with that episode's multisine, not episode 1's."""
    s = PEND.settings.with_(explore_episodes=True, explore_amplitude=1.0, explore_time=2.0)
    _, c1, _ = run_learning(PEND, seed=1, duration=0.3, settings=s)
    c1.reset_episode()
    c2 = sio.load(sio.save(c1, tmp_path / "between.npz"))
    assert c2._episode == c1._episode == 1
    np.testing.assert_array_equal(c2.explore.phases, c1.explore.phases)
    np.testing.assert_array_equal(c2.explore.amplitude, [1.0])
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
    with pytest.raises(SolcasadiError, match="not a whole solcasadi controller file"):
        sio.load(p)


def _small_learned(tmp_path, **settings):
    """A controller of ẋ = −x + u on {1, x} that has learned a little, saved as format 2."""
    from solcasadi import SOLController, SOLProblem
    from solcasadi import bases as B
    c = SOLController(SOLProblem(B.constant(1) + B.linear(1), 1, np.eye(1), 1.0),
                      flat_settings(h=0.01, min_samples=5, capacity=50, explore_amplitude=1.0, explore_time=1.0,
                                  **settings))
    x = np.array([0.5])
    for _ in range(40):
        u = c.step(x)
        x = x + 0.01 * (-x + u)
    return c, sio.save(c, tmp_path / "new.npz")


DATA = os.path.join(os.path.dirname(__file__), "data")


def test_a_file_of_format_2_loads_migrated_and_resumes_as_0_6_resumed_it():
    """pendulum_format2.npz was written by solcasadi 0.6.0 (flat settings); loaded here its settings map
    to the pendulum's components, and the resumed run gives the inputs 0.6.0 gave, sample for sample."""
    import json
    path = os.path.join(DATA, "pendulum_format2.npz")
    assert json.loads(str(np.load(path)["header"]))["version"] == 2
    c = sio.load(path)
    assert c.settings == get_system("pendulum").settings.with_(seed=4)
    ref = np.load(os.path.join(DATA, "pendulum_format2_resume.npz"))
    u = np.array([c.step(x) for x in ref["x"]])
    np.testing.assert_allclose(u, ref["u"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.Xi, ref["Xi"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.P, ref["P"], rtol=1e-12, atol=1e-12)


def _with_settings(path, out, settings: dict, version):
    """The file at ``path`` with its header's settings replaced (flat settings of an older format)."""
    import json
    z = np.load(path)
    header = json.loads(str(z["header"]))
    header["settings"], header["version"] = settings, version
    if version is None:
        del header["version"]
    np.savez(out, header=np.array(json.dumps(header)), **{k: z[k] for k in z.files if k != "header"})
    return out


@pytest.mark.parametrize("version", [1, None])
@pytest.mark.parametrize("old, model_class", [({"early_model": "full", "early_samples": 0}, "full"),
                                              ({"early_model": "linear", "early_samples": 0}, "full"),
                                              ({"early_model": "linear", "early_samples": 10 ** 9}, "linear")])
def test_format_1_files_load_migrated(tmp_path, version, old, model_class):
    c, new = _small_learned(tmp_path)
    flat = {"h": 0.01, "min_samples": 5, "capacity": 50, "explore_amplitude": 1.0, "explore_time": 1.0,
            "prior_weight": 0.0, "explore_floor": 0.0, "probe_time": 0.0, "explore_amplitude_later": None, **old}
    c2 = sio.load(_with_settings(new, tmp_path / "old.npz", flat, version))
    assert c2.settings == c.settings.with_(model_class=model_class)
    np.testing.assert_array_equal(c2.Xi, c.Xi)
    np.testing.assert_array_equal(c2.P, c.P)
    resaved = sio.load(sio.save(c2, tmp_path / "resaved.npz"))      # written again in today's format
    assert resaved.settings == c2.settings


@pytest.mark.parametrize("field, value", [("prior_weight", 0.5), ("sample_every", 2), ("p_method", "exact"),
                                          ("weight_metric", "euclid"), ("p_limit", 1e6)])
def test_an_older_file_with_a_removed_lever_on_is_refused_with_what_replaced_it(tmp_path, field, value):
    _, new = _small_learned(tmp_path)
    flat = {"h": 0.01, "min_samples": 5, "capacity": 50, "explore_amplitude": 1.0, "explore_time": 1.0,
            "weight_sigma": 0.5, "model_class": "linear", field: value}
    with pytest.raises(SolcasadiError) as e:
        sio.load(_with_settings(new, tmp_path / "old.npz", flat, 2))
    msg = str(e.value)
    assert f"setting {field}: removed" in msg and "would not behave as saved" in msg and "old.npz" in msg


def test_an_older_file_with_model_class_until_loads_it(tmp_path):
    _, new = _small_learned(tmp_path)
    flat = {"h": 0.01, "min_samples": 5, "capacity": 50, "explore_amplitude": 1.0, "explore_time": 1.0,
            "model_class": "linear", "model_class_until": 30}
    c = sio.load(_with_settings(new, tmp_path / "old.npz", flat, 2))
    assert (c.settings.identification.model_class, c.settings.identification.model_class_until) == ("linear", 30)


@pytest.mark.parametrize("cut", [0.0, 0.3, 0.9, 0.999])
def test_a_truncated_or_foreign_file_is_refused_in_one_line_naming_it(tmp_path, cut):
    _, new = _small_learned(tmp_path)
    data = open(new, "rb").read()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(data[:int(len(data) * cut)])
    with pytest.raises(SolcasadiError) as e:
        sio.load(bad)
    msg = str(e.value)
    assert "cut.npz" in msg and "not a whole solcasadi controller file" in msg and "\n" not in msg
    with pytest.raises(SolcasadiError, match="no such controller file"):
        sio.load(tmp_path / "absent.npz")


def test_save_replaces_the_file_whole_or_not_at_all(tmp_path, monkeypatch):
    c, path = _small_learned(tmp_path)
    before = open(path, "rb").read()

    def crash(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(OSError):
        sio.save(c, path)
    assert open(path, "rb").read() == before                          # the previous file is whole
    assert [f for f in os.listdir(tmp_path) if f.startswith(".solcasadi-")] == []   # no temporary left
    monkeypatch.undo()
    with pytest.raises(SolcasadiError, match="cannot write"):
        sio.save(c, "/proc/not-writable/c.npz")


def test_newer_format_is_refused_with_what_to_do(tmp_path):
    import json
    _, new = _small_learned(tmp_path)
    z = np.load(new)
    header = json.loads(str(z["header"]))
    header["version"] = sio.VERSION + 1
    np.savez(tmp_path / "future.npz", header=np.array(json.dumps(header)),
             **{k: z[k] for k in z.files if k != "header"})
    with pytest.raises(SolcasadiError, match=f"format version {sio.VERSION + 1}, newer.*upgrade solcasadi"):
        sio.load(tmp_path / "future.npz")


def test_saved_files_carry_the_format_version_and_nested_settings(tmp_path):
    import json
    c, new = _small_learned(tmp_path, model_class="linear")
    header = json.loads(str(np.load(new)["header"]))
    assert header["format"] == sio.FORMAT and header["version"] == sio.VERSION == 3
    assert header["settings"] == c.settings.as_dict() and header["settings"]["identification"]["model_class"] == "linear"
    assert sio.load(new).settings == c.settings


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
