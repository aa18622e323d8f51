"""Every failure says why: the diagnosis of a run, ``solcasadi check``, and one line per bad input."""

import json
import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

import solcasadi as sc
from solcasadi import System
from solcasadi import bases as B
from solcasadi import settings as S

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _system(name, f, n=1, **kw):
    base = dict(name=name, n=n, m=1, dynamics=f, make_bases=lambda: B.constant(n) + B.linear(n),
                Q=np.eye(n), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(n), initial_low=np.full(n, 0.3),
                initial_high=np.full(n, 0.3), domain_low=np.full(n, -1.0), domain_high=np.full(n, 1.0),
                tolerance=0.05, duration=3.0)
    base.update(kw)
    return System(**base)


def _settings(**flat):
    return S.SOLSettings(h=0.005, exploration=S.Exploration(amplitude=0.5, time=1.0)).with_(**flat)


# --- one run built to fail each way ------------------------------------------------------------------
@pytest.mark.parametrize("case, expect", [
    # an unstable plant 8x faster than a 50-sample first fit: it leaves D first
    ("before_fit", ["left D at t = ", "before the first fit (50 samples)", "faster than the settings assume",
                    "set time_scale ≈ 0.025 s"]),
    # λ far above every coefficient: each fit is the zero model, u is the exploration alone
    ("after_fits", ["left D at t = ", "fits: the learned model did not hold the plant"]),
    # |u| ≤ 0.05 cannot hold ẋ = x + u from x0 = 0.3
    ("saturated", ["left D", "the input was saturated 9", "% of the time"]),
    # P at 3000× real time with at most 2 substeps: stiff, capped
    ("capped", ["most P updates were capped (", "lower p_update.speed"]),
    # no sample admitted after the first fit (admit_tol 10⁶): the first model, from 5 samples, stays
    ("prediction_error", ["the model's prediction error stayed at", "% of |ẋ| over the last second"]),
    # a plant too slow to reach the tolerance in 1.5 s
    ("not_settled", ["did not settle: |x - x_ref| = ", "at the end (t = 1.5 s)"]),
])
def test_each_reason_on_a_run_that_fails_that_way(case, expect):
    sy = {
        "before_fit": lambda: _system("fast", lambda x, u: ca.vertcat(40 * x[0] + u[0]),
                                      settings=_settings(min_samples=50)),
        "after_fits": lambda: _system("zero_model", lambda x, u: ca.vertcat(3 * x[0] + u[0]),
                                      settings=_settings(min_samples=10, threshold=100.0)),
        "saturated": lambda: _system("bounded", lambda x, u: ca.vertcat(x[0] + u[0]), settings=_settings(min_samples=10),
                                     u_min=np.array([-0.05]), u_max=np.array([0.05])),
        "capped": lambda: _system("stiff", lambda x, u: ca.vertcat(-x[0] + u[0]), duration=1.5,
                                  settings=_settings(min_samples=10, p_speed=3000.0, p_max_substeps=2)),
        "prediction_error": lambda: _system("wavy", lambda x, u: ca.vertcat(-x[0] + u[0] + 3 * ca.sin(12 * x[0])),
                                            settings=_settings(min_samples=5, capacity=5, admit_tol=1e6)),
        "not_settled": lambda: _system("slow", lambda x, u: ca.vertcat(-0.1 * x[0] + 0.05 * u[0]), duration=1.5,
                                       settings=_settings(min_samples=10)),
    }[case]()
    res, _, _ = sc.run_learning(sy, seed=0, episodes=1)
    assert not res["regulated"]
    d = res["diagnosis"]
    assert isinstance(d, str) and "\n" not in d
    for part in expect:
        assert part in d, (part, d)


def test_a_regulated_run_has_no_diagnosis_and_the_json_carries_it():
    res, _, _ = sc.run_learning("pendulum", x0=[-0.51, -1.18], seed=0)
    assert res["regulated"] and res["diagnosis"] is None
    from solcasadi.runs import compare_lqr, sweep
    c, _ = compare_lqr("pendulum", x0=[-0.51, -1.18], duration=3.0)
    assert {"diagnosis"} <= set(c) and all("diagnosis" in c[k] for k in ("lqr", "sol", "sol_online"))
    s = sweep("pendulum", seeds=1, workers=1, with_lqr=False, duration=1.0)
    assert "diagnosis" in s["runs"][0]


def test_the_cli_prints_the_diagnosis_on_one_line(tmp_path):
    f = tmp_path / "fast.py"
    f.write_text(
        "import numpy as np, casadi as ca\nfrom solcasadi import System, bases as B, settings as S\n"
        "def system():\n"
        "    return System(name='fast', n=1, m=1, dynamics=lambda x, u: ca.vertcat(40 * x[0] + u[0]),\n"
        "        make_bases=lambda: B.constant(1) + B.linear(1), Q=np.eye(1), R=np.array([1.0]), gamma=0.1,\n"
        "        x_ref=np.zeros(1), initial_low=np.full(1, 0.3), initial_high=np.full(1, 0.3),\n"
        "        domain_low=-np.ones(1), domain_high=np.ones(1), tolerance=0.05, duration=3.0,\n"
        "        settings=S.SOLSettings(identification=S.Identification(min_samples=50),\n"
        "                               exploration=S.Exploration(amplitude=0.5, time=1.0)))\n")
    p = subprocess.run([sys.executable, "-m", "solcasadi.cli", "run", f"{f}:system"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0
    why = [line for line in p.stdout.splitlines() if line.strip().startswith("why:")]
    assert len(why) == 1 and "before the first fit" in why[0]


# --- solcasadi check ------------------------------------------------------------------------------------
def test_check_on_a_benchmark_names_the_collinear_pairs_and_the_time_scale():
    from solcasadi.check import check
    r = check("pendulum")
    assert r["stabilisable"] and r["initial_set_inside_domain"] and not r["input_gain_vanishes"]
    assert ["x1", "sin(x1)"] == r["collinear_bases"][0][:2]
    assert r["time_scale_source"] == "estimated" and r["settings_source"] == "documented"
    assert r["time_scale"] == pytest.approx(1 / 5.74, rel=2e-3)     # the LQR loop: sqrt(1.14 * 28.9) = 5.74/s
    assert r["input_gain"] == [[0.0], [40.0]]
    p = subprocess.run([sys.executable, "-m", "solcasadi.cli", "check", "pendulum", "--json"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and json.loads(p.stdout)["system"] == "pendulum" and p.stderr == ""


def test_check_on_a_user_file_finds_what_would_fail():
    from solcasadi.check import check
    # x1 is not reachable through u and unstable: not stabilisable; no constant basis: the gain vanishes
    sy = _system("stuck", lambda x, u: ca.vertcat(x[0], u[0]), n=2, make_bases=lambda: B.linear(2),
                 settings=_settings(min_samples=10))
    r = check(sy)
    assert not r["stabilisable"] and r["unreachable_unstable_modes"] == [[1.0, 0.0]]
    assert r["input_gain_vanishes"]
    assert any("not stabilisable" in w for w in r["warnings"]) and any("constant" in w for w in r["warnings"])
    spec = os.path.join(ROOT, "examples", "systems", "mass_spring_damper.py") + ":system"
    p = subprocess.run([sys.executable, "-m", "solcasadi.cli", "check", spec], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0 and "suggested settings" in p.stdout and "stabilisable: yes" in p.stdout


def test_the_readme_command_prints_no_warning():
    p = subprocess.run([sys.executable, "-W", "default", "-m", "solcasadi.cli", "compare-lqr", "pendulum", "--x0",
                        "3.27", "1.92", "--duration", "2"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "Warning" not in p.stderr and "warn" not in p.stdout.lower()


# --- bad input: one line, no traceback, the argument's name --------------------------------------------
_BAD = '''
import numpy as np, casadi as ca
from solcasadi import System, bases as B
def base(**kw):
    d = dict(name="b", n=2, m=1, dynamics=lambda x, u: ca.vertcat(x[1], u[0]),
             make_bases=lambda: B.constant(2) + B.linear(2), Q=np.eye(2), R=np.array([1.0]), gamma=0.1,
             x_ref=np.zeros(2), initial_low=np.full(2, -0.1), initial_high=np.full(2, 0.1),
             domain_low=np.full(2, -5.0), domain_high=np.full(2, 5.0), tolerance=0.05, duration=2.0)
    d.update(kw)
    return System(**d)
def my_plant(x, u):
    return ca.vertcat(x[1], u[0], 0)
def raising_plant(x, u):
    raise KeyError("mass")
def swapped():
    return base(domain_low=np.full(2, 5.0), domain_high=np.full(2, -5.0))
def outside():
    return base(initial_high=np.array([0.1, 9.0]))
def wrong_shape():
    return base(dynamics=my_plant)
def raising():
    return base(dynamics=raising_plant)
def good():
    return base()
'''


@pytest.fixture(scope="module")
def bad_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("bad") / "plants.py"
    p.write_text(_BAD)
    return str(p)


def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "solcasadi.cli", *argv], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


@pytest.mark.parametrize("argv, fragments", [
    (["run", "{f}:swapped"], ["domain_low[0] = 5 must be below domain_high[0] = -5"]),
    (["run", "{f}:outside"], ["initial_high[1] = 9 is above", "upper bound 5"]),
    (["run", "{f}:wrong_shape"], ["dynamics my_plant (plants.py:", "returned shape (3, 1)", "n = 2 states"]),
    (["run", "{f}:raising"], ["dynamics raising_plant (plants.py:", "raised KeyError"]),
    (["run", "{f}:good", "--x0", "0", "7"], ["x0[1] = 7 is above", "upper bound 5"]),
    (["run", "pendulum", "--x0", "-20", "0"], ["x0[0] = -20 is below pendulum's domain D's lower bound -12.5664"]),
    (["codegen", "pendulum", "--out", "{f}"], ["--out", "is a file, not a folder"]),
    (["codegen", "pendulum", "--out", "/proc/no/such"], ["--out '/proc/no/such' cannot be made"]),
    (["run", "pendulum", "--duration", "1", "--plot", "{f}"], ["--plot", "is a file, not a folder"]),
    (["run", "pendulum", "--set", "explore_amplitud=1"], ["unknown setting 'explore_amplitud'; did you mean "
                                                          "'explore_amplitude'"]),
    (["run", "pendulum", "--system-set", "time_scal=0.1"], ["'time_scal' is not a System field",
                                                            "did you mean 'time_scale'"]),
    (["run", "pendulum", "--system-set", "time_scale=0.1"], ["pendulum", "documented settings"]),
])
def test_bad_input_is_one_line_naming_it(bad_file, argv, fragments):
    p = _cli(*[a.format(f=bad_file) for a in argv])
    assert p.returncode == 2, p.stdout + p.stderr
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("solcasadi: error: ") and "Traceback" not in p.stderr
    for frag in fragments:
        assert frag in err[0], (frag, err[0])


def test_system_fields_from_the_command_line_rederive_suggested_settings(bad_file):
    p = _cli("run", f"{bad_file}:good", "--system-set", "time_scale=0.5", "--duration", "0.5", "--json")
    assert p.returncode == 0, p.stderr
    st = json.loads(p.stdout)["settings"]
    assert st["h"] == pytest.approx(0.01)                       # τ/50 of the new time scale
    p2 = _cli("run", f"{bad_file}:good", "--duration", "0.5", "--json")
    assert json.loads(p2.stdout)["settings"]["h"] != st["h"]


def test_version_and_help_on_every_option():
    p = _cli("--version")
    assert p.returncode == 0 and p.stdout.strip() == f"solcasadi {sc.__version__}"
    from solcasadi.cli import parser
    missing = []

    def walk(ap, path):
        for act in ap._actions:
            if act.__class__.__name__ == "_SubParsersAction":
                for name, sub in act.choices.items():
                    walk(sub, path + [name])
            elif act.help in (None, "") and act.dest != "help":
                missing.append(" ".join(path + [act.dest]))
    walk(parser(), ["solcasadi"])
    assert missing == []
