"""The paper's Example 1: regulation, the LQR comparison, a success rate."""

import numpy as np
import pytest

import solcasadi as sc
from solcasadi.runs import compare_lqr, sweep


@pytest.mark.parametrize("x0", [[-0.51, -1.18], [3.27, 1.92]])
def test_paper_comparison(x0):
    res, trajs = compare_lqr("pendulum", x0, seed=0)
    for key in ("lqr", "sol", "sol_online"):
        assert res[key]["regulated"], key
        assert np.linalg.norm(res[key]["final_state"]) < 0.05
    if x0 == [3.27, 1.92]:
        # the paper's claim: away from the equilibrium the learned SOL controller costs less than LQR
        assert res["sol"]["cost"] < res["lqr"]["cost"]
    # same plant, same cost: LQR cost recomputed by trapezoid on its samples agrees with the RK4 quadrature
    tr = trajs["lqr"]
    e = np.exp(-0.1 * tr.t[:-1]) * (np.sum(tr.x[:-1] ** 2, axis=1) + 2.0 * tr.u[:, 0] ** 2)
    assert np.sum(e) * 0.005 == pytest.approx(res["lqr"]["cost"], rel=2e-2)


def test_lqr_gain_is_python_control_on_casadi_linearisation():
    import control
    system = sc.get_system("pendulum")
    A = np.array([[0.0, -1.0], [-19.6, -1.0]])
    B = np.array([[0.0], [40.0]])
    K, _, _ = control.lqr(A - 0.05 * np.eye(2), B, np.eye(2), np.array([[2.0]]))
    np.testing.assert_allclose(system.lqr().K, K, rtol=1e-10)


def test_success_rate_on_seeded_starts():
    res = sweep("pendulum", seeds=10, first_seed=200, workers=1, with_lqr=False)
    assert res["success_rate"] == 1.0, res["failed_seeds"]


def test_sweep_parallel_equals_serial():
    a = sweep("pendulum", seeds=2, first_seed=7, workers=1, with_lqr=True, duration=3.0)
    b = sweep("pendulum", seeds=2, first_seed=7, workers=2, with_lqr=True, duration=3.0)
    strip = lambda r: [{k: v for k, v in row.items() if k != "wall_time"} for row in r["runs"]]  # noqa: E731
    assert strip(a) == strip(b)


def test_pooled_sweep_leaves_the_callers_blas_threads_as_they_were():
    """The pool limits BLAS to one thread in the parent before forking; the caller gets its own limits back."""
    from threadpoolctl import threadpool_info
    before = [(i["internal_api"], i["num_threads"]) for i in threadpool_info()]
    assert before, "numpy's BLAS should be visible to threadpoolctl"
    sweep("pendulum", seeds=2, first_seed=7, workers=2, with_lqr=False, duration=1.0)
    assert [(i["internal_api"], i["num_threads"]) for i in threadpool_info()] == before


def test_sweep_speedup_reports_pairs_and_agreement():
    from benchmarks.online import sweep_speedup
    r = sweep_speedup("pendulum", seeds=2, workers=2, repeat=2)
    assert r["identical"] is True
    lo, hi = r["ratio_range"]
    assert 0 < lo <= hi and r["serial_s"] > 0 and r["parallel_s"] > 0
    # the workers' CPU is counted (children joined at the pool's exit): without it the ratio would be ~0
    assert 0.5 < r["cpu_ratio"] < 3.0
    assert r["steal_s"] is None or (len(r["steal_s"]) == 2 and min(r["steal_s"]) >= 0)


def test_sweep_on_dask_local_cluster_equals_serial():
    distributed = pytest.importorskip("distributed")
    serial = sweep("pendulum", seeds=3, first_seed=30, workers=1, with_lqr=False, duration=2.0)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = sweep("pendulum", seeds=3, first_seed=30, with_lqr=False, duration=2.0, scheduler=client)
    strip = lambda r: [{k: v for k, v in row.items() if k != "wall_time"} for row in r["runs"]]  # noqa: E731
    assert strip(remote) == strip(serial)
    assert remote["workers"] == 2


def test_unreachable_scheduler_is_a_clear_error():
    pytest.importorskip("distributed")
    with pytest.raises(sc.ParameterError, match="cannot reach the dask scheduler"):
        sweep("pendulum", seeds=1, scheduler="tcp://127.0.0.1:1", duration=1.0)
