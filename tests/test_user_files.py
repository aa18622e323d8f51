"""A user's own system, in a file outside the package: the CLI (run, sweep, compare-lqr, codegen),
the Python functions behind it, and the errors of a file that cannot give its system."""

import contextlib
import io
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import solcasadi
from solcasadi import ArgumentError, SystemFileError, UnknownSystemError
from solcasadi.cli import main
from solcasadi.runs import LQRComparison, compare_lqr, run_learning, sweep
from solcasadi.systems import load_system, system_from_file

# A damped inverted pendulum, written as a user would: public API only, explicit settings.
PLANT = '''
import casadi as ca
import numpy as np

from solcasadi import SOLSettings, System
from solcasadi import bases as B
from conftest import flat_settings


def dynamics(x, u):
    return ca.vertcat(x[1], 9.81 * ca.sin(x[0]) - 0.5 * x[1] + 2.0 * u[0])


def plant():
    return System(
        name="damped_pendulum", n=2, m=1, dynamics=dynamics,
        make_bases=lambda: B.constant(2) + B.linear(2) + B.sin(2, [0]),
        Q=np.eye(2), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(2),
        initial_low=np.array([-0.5, -0.5]), initial_high=np.array([0.5, 0.5]),
        domain_low=np.array([-3.2, -10.0]), domain_high=np.array([3.2, 10.0]),
        tolerance=0.05, duration=6.0,
        settings=flat_settings(h=0.005, control_every=2, threshold=0.05, capacity=200, min_samples=20,
                             derivative="midpoint", explore_amplitude=0.5, explore_time=1.0))


instance = plant()
not_a_system = 42


def broken():
    raise ValueError("no such plant")


def wrong_type():
    return "a string"
'''


@pytest.fixture(scope="module")
def plant_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("user")
    path = d / "my_plant.py"
    path.write_text(PLANT)
    return str(path)


def _cli(argv):
    """main(argv) in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
    return code, out.getvalue(), err.getvalue()


def test_system_is_exported_at_the_top_level():
    from solcasadi import System
    assert System is solcasadi.systems.System and "System" in solcasadi.__all__


def test_load_system_forms(plant_file):
    a, b = load_system(f"{plant_file}:plant"), load_system(f"{plant_file}:instance")
    assert a.name == b.name == "damped_pendulum" and a.settings.h == 0.005
    assert load_system(a) is a
    assert load_system("pendulum").name == "pendulum"


def test_cli_run_on_a_user_file(plant_file, tmp_path):
    code, out, err = _cli(["run", f"{plant_file}:plant", "--seed", "0", "--json", "--plot", str(tmp_path)])
    assert code == 0, err
    res = json.loads(out)
    assert res["system"] == "damped_pendulum" and res["regulated"] and res["cost_comparable"]
    np.testing.assert_allclose(res["x0"], load_system(f"{plant_file}:plant").sample_x0(0))
    # the model it identifies is the user's plant (ẋ2 = −0.5 x2 + 9.81 sin x1 + 2 u)
    assert res["identified"][1] == "ẋ2 = -0.500 x2 + 9.810 sin(x1) + 2.000 u"
    assert (tmp_path / "damped_pendulum_states.png").stat().st_size > 0


def test_cli_sweep_on_a_user_file(plant_file):
    code, out, err = _cli(["sweep", f"{plant_file}:instance", "--seeds", "3", "--workers", "1", "--json"])
    assert code == 0, err
    res = json.loads(out)
    assert res["system"] == "damped_pendulum" and res["seeds"] == 3
    assert [r["seed"] for r in res["runs"]] == [0, 1, 2]
    assert res["regulated"] == sum(r["regulated"] for r in res["runs"]) >= 2
    assert res["cost_ratio_seeds"] == sum(r["cost_ratio_vs_lqr"] is not None for r in res["runs"])


def test_cli_compare_lqr_on_a_user_file_x0_from_the_seed(plant_file):
    code, out, err = _cli(["compare-lqr", f"{plant_file}:plant", "--seed", "1", "--json"])
    assert code == 0, err
    res = json.loads(out)
    np.testing.assert_allclose(res["x0"], load_system(f"{plant_file}:plant").sample_x0(1))
    for key in ("lqr", "sol", "sol_online"):
        assert {"cost", "cost_comparable", "regulated", "time_to_regulate", "final_state"} <= set(res[key])
        assert res[key]["regulated"], key
    # the frozen learned controller is close to LQR on a plant SOL's bases describe exactly
    assert res["cost_ratio_vs_lqr"] == pytest.approx(res["sol"]["cost"] / res["lqr"]["cost"])
    assert 0.9 < res["cost_ratio_vs_lqr"] < 1.1


def test_cli_codegen_on_a_user_file_compiles_and_matches_python(plant_file, tmp_path):
    out = tmp_path / "c"
    code, text, err = _cli(["codegen", f"{plant_file}:plant", "--out", str(out)])
    assert code == 0, err
    assert (out / "damped_pendulum_sol.c").exists() and "wrote" in text
    if not shutil.which("gcc"):
        pytest.skip("gcc not found: compiling the generated C is not checked")
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-Dcasadi_real=double"]
    srcs = [str(out / f) for f in ("main.c", "damped_pendulum_funcs.c", "damped_pendulum_kernels.c",
                                   "damped_pendulum_sol.c", "damped_pendulum_plant.c")]
    exe = str(tmp_path / "example")
    subprocess.run(["gcc", *flags, *srcs, "-o", exe, "-lm"], check=True, capture_output=True, timeout=300)
    csv = subprocess.run([exe], check=True, capture_output=True, text=True, timeout=120).stdout.splitlines()
    assert csv[0] == "t,x1,x2,u1,J"
    J_c = float(csv[-1].split(",")[-1])
    # the same closed loop in Python: x0 of seed 0, exploration of seed 0, the system's duration
    res = run_learning(f"{plant_file}:plant", seed=0).result
    assert J_c == pytest.approx(res["cost"], rel=1e-9)      # measured: 4e-14


def test_python_functions_take_a_system_object(plant_file):
    system = load_system(f"{plant_file}:plant")
    ser = sweep(system, seeds=2, first_seed=4, workers=1, duration=3.0)      # was: unhashable type
    par = sweep(system, seeds=2, first_seed=4, workers=2, duration=3.0)      # forked workers find it
    assert [r["x0"] for r in ser["runs"]] == [r["x0"] for r in par["runs"]]
    assert [r["cost"] for r in ser["runs"]] == [r["cost"] for r in par["runs"]]
    assert system.problem.__func__ is type(system).problem      # the caller's object is not patched
    cmp = compare_lqr(system, [0.3, -0.2], seed=0, duration=3.0)
    assert isinstance(cmp, LQRComparison) and set(cmp.trajectories) == {"lqr", "sol", "sol_online"}
    assert cmp.result["x0"] == [0.3, -0.2]


def test_bad_files_give_one_line_naming_file_and_name(plant_file, tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import nonexistent_module_xyz\n")
    cases = [
        (f"{tmp_path}/missing.py:plant", "missing.py", "not found"),
        (f"{plant_file}:nosuch", "nosuch", "has no 'nosuch'"),
        (f"{plant_file}:not_a_system", "not_a_system", "must be a solcasadi.System"),
        (f"{plant_file}:broken", "broken", "raised ValueError: no such plant"),
        (f"{plant_file}:wrong_type", "wrong_type", "must return a solcasadi.System, got str"),
        (f"{bad}:plant", "bad.py", "raised ModuleNotFoundError"),
    ]
    for spec, name, fragment in cases:
        for command in ("run", "sweep", "compare-lqr", "codegen"):
            code, out, err = _cli([command, spec])
            lines = err.strip().splitlines()
            assert code == 2 and len(lines) == 1, (command, spec, err)
            assert lines[0].startswith("solcasadi: error: ") and name in lines[0] and fragment in lines[0], lines


def test_bad_files_raise_typed_errors(plant_file, tmp_path):
    with pytest.raises(SystemFileError, match="not found"):
        system_from_file(str(tmp_path / "nope.py"), "plant")
    with pytest.raises(SystemFileError, match="it defines .*plant"):
        system_from_file(plant_file, "nosuch")
    with pytest.raises(ArgumentError, match="not_a_system"):
        load_system(f"{plant_file}:not_a_system")
    with pytest.raises(SystemFileError, match="broken"):
        load_system(f"{plant_file}:broken")
    with pytest.raises(UnknownSystemError):
        load_system("nosuch")
    with pytest.raises(ArgumentError):
        load_system(3)
    assert issubclass(SystemFileError, ImportError)


def test_bad_file_in_a_fresh_process_no_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "solcasadi.cli", "run", f"{tmp_path}/gone.py:plant"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"solcasadi: error: system file '{tmp_path}/gone.py' not found"


def test_malformed_spec_is_a_usage_error():
    code, _, err = _cli(["run", "plant.py:1x"])
    assert code == 2 and "not of the form FILE.py:NAME" in err
    code, _, err = _cli(["compare-lqr", "nosuch"])
    assert code == 2 and "invalid choice: 'nosuch'" in err and "FILE.py:NAME" in err
