"""The command line: the JSON contract and user errors without tracebacks."""

import json
import subprocess
import sys

import pytest

from solcasadi.cli import main

CONTRACT = {"system", "x0", "seed", "regulated", "time_to_regulate", "cost", "duration", "steps",
            "wall_time", "episodes_used", "identified", "value_function", "final_state"}


def test_run_json_contract(capsys, tmp_path):
    assert main(["run", "pendulum", "--seed", "3", "--duration", "4", "--json", "--plot", str(tmp_path)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert CONTRACT <= set(res)
    assert res["system"] == "pendulum" and res["seed"] == 3 and len(res["x0"]) == 2
    assert res["steps"] == 800 and res["duration"] == pytest.approx(4.0)
    assert res["identified"][0].startswith("ẋ1 = ") and res["value_function"].startswith("V(x) = ")
    assert all((tmp_path / f).stat().st_size > 0 for f in ("pendulum_states.png", "pendulum_vpe.png"))


def test_run_default_x0_drawn_from_seed(capsys):
    main(["run", "pendulum", "--seed", "11", "--duration", "1", "--json"])
    a = json.loads(capsys.readouterr().out)
    main(["run", "pendulum", "--seed", "11", "--duration", "1", "--json"])
    b = json.loads(capsys.readouterr().out)
    assert a["x0"] == b["x0"] and abs(a["x0"][0]) <= 3.1416 and abs(a["x0"][1]) <= 4


def test_compare_lqr_json(capsys, tmp_path):
    assert main(["compare-lqr", "pendulum", "--x0", "3.27", "1.92", "--json", "--plot", str(tmp_path)]) == 0
    res = json.loads(capsys.readouterr().out)
    for key in ("lqr", "sol", "sol_online"):
        assert {"cost", "cost_comparable", "regulated", "time_to_regulate"} <= set(res[key])
    assert res["cost_ratio_vs_lqr"] == res["sol"]["cost"] / res["lqr"]["cost"]
    assert (tmp_path / "compare_lqr_3.27_1.92.png").exists()


def test_compare_lqr_any_system_x0_from_the_seed(capsys):
    from solcasadi.systems import get_system
    assert main(["compare-lqr", "lorenz", "--seed", "2", "--duration", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["system"] == "lorenz" and res["x0"] == get_system("lorenz").sample_x0(2).tolist()
    assert {"lqr", "sol", "sol_online"} <= set(res) and len(res["lqr"]["gain"]) == 1


def test_set_changes_the_settings_of_the_run(capsys):
    argv = ["run", "pendulum", "--seed", "3", "--duration", "2", "--json"]
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main(argv + ["--set", "ridge=1e-3", "--set", "law=sampled", "--set", "p_update.speed=2"]) == 0
    changed = json.loads(capsys.readouterr().out)
    assert plain["settings"]["identification"]["ridge"] != 1e-3 and plain["settings"]["p_update"]["kind"] == "continuous"
    assert changed["settings"]["identification"]["ridge"] == 1e-3
    assert changed["settings"]["p_update"] == {"kind": "sampled", "speed": 2.0, "hold_until_model": False,
                                               "warm_time": 0.0}
    assert {k: v for k, v in changed["settings"].items() if k not in ("identification", "p_update")} == \
        {k: v for k, v in plain["settings"].items() if k not in ("identification", "p_update")}
    assert changed["cost"] != plain["cost"]


def test_sweep_set_is_reported(capsys):
    assert main(["sweep", "pendulum", "--seeds", "2", "--workers", "1", "--no-lqr", "--duration", "2",
                 "--set", "ridge=1e-3", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["set"] == {"ridge": 1e-3} and len(res["runs"]) == 2


def test_robustness_and_codegen_bench_are_subcommands(capsys):
    with pytest.raises(SystemExit) as e:
        main(["robustness", "--help"])
    assert e.value.code == 0 and "usage: solcasadi robustness" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["codegen-bench", "--help"])
    assert e.value.code == 0 and "usage: solcasadi codegen-bench" in capsys.readouterr().out


@pytest.mark.parametrize("argv, fragment", [
    (["run", "nosuch"], "invalid choice: 'nosuch'"),
    (["run", "pendulum", "--x0", "1", "abc"], "'abc' is not a number"),
    (["run", "pendulum", "--x0", "1", "nan"], "not a finite number"),
    (["run", "pendulum", "--x0", "1", "2", "3"], "x0 for pendulum must have 2 entries, got 3"),
    (["run", "pendulum", "--seed", "-1"], "must be >= 0"),
    (["run", "pendulum", "--duration", "0"], "must be > 0"),
    (["compare-lqr", "pendulum", "--x0", "1"], "x0 for pendulum must have 2 entries, got 1"),
    (["compare-lqr", "nosuch"], "invalid choice: 'nosuch'"),
    (["run", "no_such_file.py:plant"], "system file 'no_such_file.py' not found"),
    (["robustness", "noise", "nosuch"], "invalid choice: 'nosuch'"),
    (["codegen-bench", "nosuch"], "unknown system 'nosuch'"),
    (["sweep", "pendulum", "--seeds", "0"], "must be >= 1"),
    (["sweep", "pendulum", "--set", "ridge"], "'ridge' is not NAME=VALUE"),
    (["run", "pendulum", "--set", "ridg=1e-3"], "unknown setting 'ridg'; did you mean 'ridge'?"),
    (["run", "pendulum", "--set", "ridge=-1"], "identification.ridge must be a finite number >= 0, got -1"),
    (["codegen", "pendulum", "--set", "law=nosuch"], "law must be"),
])
def test_user_errors_one_line_no_traceback(argv, fragment):
    p = subprocess.run([sys.executable, "-m", "solcasadi.cli", *argv], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert fragment in p.stderr
    assert "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith("solcasadi")


def test_bench_json_contract(capsys):
    """`solcasadi bench --json` runs end to end (the generated C timing included when gcc is
    there) and has the issue's shape: {"systems": {NAME: {..., "speedup_vs_numpy": X}}}."""
    import shutil
    assert main(["bench", "--systems", "pendulum", "--repeat", "1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)["systems"]["pendulum"]
    assert r["speedup_vs_numpy"] > 0 and r["control_update_us"] > 0
    assert r["max_rel_diff_vs_numpy"] < 1e-9       # ours and the numpy baseline compute the same update
    assert r["speedup_vs_peer"] > 0 and r["peer_online_update_us"] > 0    # the peer's recipe, same run
    assert r["peer_max_rel_diff_P"] < 1e-3          # RK45 at scipy's default tolerances, same P update
    if shutil.which("gcc") and shutil.which("make"):
        assert r["c_step_us"] > 0
