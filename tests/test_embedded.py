"""The generated controllers on a Cortex-M under QEMU: `make qemu-m4` (Cortex-M4F, float, mps2-an386)
and `make qemu-m7` (Cortex-M7, double, mps2-an500) print the same summary line as the host's
portable builds (`make REAL=float ARCH=` and `make ARCH=`), for the four benchmarks and a user problem;
the timing target reports its numbers, and the call-graph stack bound covers the measured stack."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from solcasadi import Plant, SOLProblem
from solcasadi import bases as B
from solcasadi.codegen import generate
from conftest import flat_settings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOOLS = ("gcc", "make", "arm-none-eabi-gcc", "arm-none-eabi-nm", "qemu-system-arm")
MISSING = [t for t in TOOLS if shutil.which(t) is None]
if "arm-none-eabi-gcc" not in MISSING and not os.path.isfile(subprocess.run(
        ["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard",
         "-print-file-name=librdimon.a"], capture_output=True, text=True).stdout.strip()):
    MISSING.append("newlib's librdimon.a")

pytestmark = pytest.mark.skipif(
    bool(MISSING), reason=f"{', '.join(MISSING)} not found: the Cortex-M targets need the Debian packages "
                          "gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm")

#: Host builds without FMA contraction, as the QEMU targets (-ffp-contract=off), on any host CPU.
HOST_CFLAGS = "CFLAGS=-std=c99 -O1 -ffp-contract=off -Wall -Wextra -Werror -pedantic"
#: The target builds at -O1 as well: quicker to compile, the same IEEE arithmetic as -O3.
ARM_CFLAGS = "ARM_CFLAGS=-std=c99 -O1 -ffp-contract=off -Wall -Wextra -Werror -pedantic"
#: main's arguments per benchmark: run lengths that keep QEMU quick and still cover fits, stiff P
#: updates and, for the double pendulum, the P warm start at the first fit; a seeded start
#: (--seed, drawn in main as System.sample_x0) for Lorenz; the example's defaults for the pendulum.
ARGS = {"pendulum": [], "lorenz": ["--seed", "2"], "cartpole": ["--duration", "3.0"],
        "double_pendulum": ["--duration", "2.5"]}
COUNTERS = ("samples", "fits", "db", "admitted", "rejected_samples", "control_updates", "stiff_updates", "capped_updates",
            "stiff_retries", "p_resets", "nonfinite_u", "warm_starts", "regulated", "episodes", "seed")


def _summary(text):
    lines = [ln for ln in text.splitlines() if ln.startswith("stop=")]
    assert lines, f"no summary line in:\n{text}"
    return dict(re.findall(r"(\w+)=(\S+)", lines[-1]))


def _make(d, *args, timeout=900):
    r = subprocess.run(["make", "-s", "-C", str(d), *args], capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"make {' '.join(args)} failed:\n{r.stdout}\n{r.stderr}"
    return r


def _host(d, prefix, real, args):
    _make(d, "clean")
    _make(d, HOST_CFLAGS, f"REAL={real}", "ARCH=", f"{prefix}_example")
    r = subprocess.run([str(d / f"{prefix}_example"), *args], capture_output=True, text=True, check=True)
    return _summary(r.stderr)


def _same_run(target, host, label):
    """Stop reason, regulated (main's simulate.regulation), every counter; J to 1e-4 relative."""
    assert target["stop"] == host["stop"], f"{label}: stop {target['stop']} on the target, {host['stop']} on the host"
    for k in COUNTERS:
        assert target[k] == host[k], f"{label}: {k} = {target[k]} on the target, {host[k]} on the host"
    Jt, Jh = float(target["J"]), float(host["J"])
    assert abs(Jt - Jh) <= 1e-4 * abs(Jh), f"{label}: J = {Jt!r} on the target, {Jh!r} on the host"


def _check_folder(d, prefix, args):
    qargs = "QEMU_ARGS=" + " ".join(args)
    for real, target in (("float", "qemu-m4"), ("double", "qemu-m7")):
        host = _host(d, prefix, real, args)
        on_target = _summary(_make(d, ARM_CFLAGS, qargs, target).stderr)
        _same_run(on_target, host, f"{prefix} {target}")
    return on_target


@pytest.mark.parametrize("name", ["pendulum", "lorenz", "cartpole", "double_pendulum"])
def test_benchmark_on_cortex_m_matches_host(tmp_path, name):
    """generated/NAME under QEMU: the M4F float line is the host float build's, the M7 double line the
    host double build's (stop, regulated, every counter; J to 1e-4 relative)."""
    d = tmp_path / name
    shutil.copytree(os.path.join(ROOT, "generated", name), d)
    s = _check_folder(d, name, ["-q"] + ARGS[name])
    assert int(s["fits"]) > 0 and int(s["control_updates"]) > 0
    if "--seed" in ARGS[name]:      # the seed reached main through the semihosting command line
        assert s["seed"] == ARGS[name][ARGS[name].index("--seed") + 1]


def _user_problem():
    """n = 3, m = 2, a custom basis, x_ref != 0, one bounded input, backward differences, ridge."""
    import casadi as ca
    x = B.state(3)
    phi = B.constant(3) + B.linear(3) + B.custom([x[0] * ca.cos(x[1])], ["x1*cos(x2)"])
    pr = SOLProblem(phi, m=2, Q=np.diag([1.0, 2.0, 0.5]), R=[1.0, 3.0], gamma=0.2, x_ref=[0.1, 0.0, -0.2],
                    u_min=[-2.0, -np.inf], u_max=[2.0, np.inf])
    st = flat_settings(h=0.01, control_every=3, threshold=0.02, capacity=60, min_samples=30, derivative="backward",
                     admit_tol=0.05, ridge=1e-6, p_substeps=3, explore_amplitude=0.5, explore_time=2.0, seed=3)
    xs, us = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    f = ca.Function("f", [xs, us], [ca.vertcat(xs[1], -2 * ca.sin(xs[0]) - 0.3 * xs[1] + us[0],
                                               -xs[2] + 0.5 * us[1] + 0.2 * xs[0])])
    return pr, st, Plant(f, pr.Q, pr.R, pr.gamma, pr.x_ref)


def test_user_problem_on_cortex_m_matches_host(tmp_path):
    """A problem rendered in the test (not a benchmark) gets the same Cortex-M targets and the same lines."""
    pr, st, plant = _user_problem()
    generate(pr, str(tmp_path), st, prefix="myctrl", plant=plant, x0=[0.5, 0.0, 0.3], duration=6.0)
    s = _check_folder(tmp_path, "myctrl", ["-q", "--x0", "0.4", "0.1", "0.2"])
    assert int(s["fits"]) > 0


def test_time_target_and_stack_bound(tmp_path):
    """`make qemu-m4-time` counts instructions per sol_step and measures its stack; the worst case is
    at least the median; the stack bound of the linked program (libm and soft-float included) covers
    the measured stack and the compiler's call-graph bound of the generated code alone."""
    from solcasadi.codegen.stack import worst_stack, worst_stack_elf
    d = tmp_path / "pendulum"
    shutil.copytree(os.path.join(ROOT, "generated", "pendulum"), d)
    r = _make(d, ARM_CFLAGS, "QEMU_ARGS=-q --duration 2.0", "qemu-m4-time")
    assert _summary(r.stderr)["samples"] == "400"
    m = re.search(r"sol_step instructions: median=(\d+) p99=(\d+) worst=(\d+) .*calls=(\d+).* stack (\d+) bytes",
                  r.stderr)
    assert m, r.stderr
    median, p99, worst, calls, stack = (int(v) for v in m.groups())
    assert calls == 400 and 0 < median <= p99 <= worst
    dis = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(d / "pendulum_m4_time.elf")],
                         capture_output=True, text=True, check=True).stdout
    bound = worst_stack_elf(dis, "pendulum_sol_step")
    assert bound.bytes >= stack, f"stack bound {bound.bytes} below the measured {stack} bytes"
    _make(d, ARM_CFLAGS, "arm-size")
    texts = [(d / "arm-m4" / f).read_text() for f in ("pendulum_funcs.ci", "pendulum_sol.ci")]
    generated_only = worst_stack(texts, "pendulum_sol_step")
    assert 0 < generated_only.bytes <= bound.bytes and "sin" in generated_only.unknown
