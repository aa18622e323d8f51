"""Noise, plant-switch events, the smoothed derivative, forgetting and saturation."""

import numpy as np
import pytest

from solcasadi import SOLController, SOLProblem, SolcasadiError
from solcasadi import bases as B
from solcasadi.identify import OnlineIdentifier, SmoothedDifference, slope_weights
from solcasadi.robustness import faulted_plant, run_fault, run_limited, run_noisy, state_scale
from solcasadi.simulate import simulate
from solcasadi.systems import get_system
from conftest import flat_settings
from solcasadi.settings import FifoDatabase, Forgetting, Identification

PEND = get_system("pendulum")


def test_slope_weights_give_the_least_squares_slope():
    rng = np.random.default_rng(1)
    for w in (1, 2, 5, 20):
        x = rng.normal(size=w + 1)
        k = np.arange(w + 1)
        slope = np.polyfit(k, x, 1)[0]
        c = slope_weights(w)
        assert c.sum() == pytest.approx(1.0) and np.all(c > 0)
        assert c @ np.diff(x) == pytest.approx(slope, rel=1e-12, abs=1e-12)
    with pytest.raises(SolcasadiError, match="window"):
        slope_weights(0)


def test_smoothed_difference_is_exact_for_a_model_linear_in_theta():
    """Averaging Θ with the same weights keeps (Θ̄, ẋ̄) on the model even when u changes in the window."""
    pr = SOLProblem(B.constant(2) + B.linear(2) + B.sin(2), 1, np.eye(2), 2.0)
    rng = np.random.default_rng(0)
    Xi = rng.normal(size=(2, pr.K))
    sm = SmoothedDifference(6)
    out = None
    for i in range(8):
        xm, u = rng.normal(size=2), rng.normal(size=1)
        th = np.asarray(pr.theta(xm, u)).ravel()
        out = sm.push(th, Xi @ th)
        assert (out is None) == (i < 5)
    th_bar, xd_bar = out
    np.testing.assert_allclose(Xi @ th_bar, xd_bar, rtol=1e-12, atol=1e-12)


def test_smoothed_derivative_cuts_the_noise_of_differences():
    h, sigma, w = 0.005, 0.01, 20
    rng = np.random.default_rng(3)
    t = np.arange(4000) * h
    x = np.sin(2 * t) + sigma * rng.standard_normal(t.size)
    mid = np.diff(x) / h
    true_mid = 2 * np.cos(2 * (t[:-1] + h / 2))
    c = slope_weights(w)
    sm = np.array([c @ mid[i:i + w] for i in range(mid.size - w)])
    true_sm = np.array([c @ true_mid[i:i + w] for i in range(mid.size - w)])
    e_mid, e_sm = np.std(mid - true_mid), np.std(sm - true_sm)
    assert e_mid == pytest.approx(np.sqrt(2) * sigma / h, rel=0.05)
    assert e_sm == pytest.approx(np.sqrt(12 / (w * (w + 1) * (w + 2))) * sigma / h, rel=0.1)
    assert e_sm < e_mid / 20


def test_noise_reaches_only_the_controller_and_is_seeded():
    seen = []

    class Rec:
        def step(self, x):
            seen.append(np.array(x))
            return np.zeros(1)

    scale = state_scale(PEND, "initial")
    np.testing.assert_allclose(scale, [np.pi, 4.0])
    kw = dict(duration=0.5, h=0.005, noise=0.01 * scale, noise_seed=7)
    tr = simulate(PEND.plant(), Rec(), [0.1, 0.0], **kw)
    clean = simulate(PEND.plant(), Rec(), [0.1, 0.0], duration=0.5, h=0.005)
    np.testing.assert_allclose(tr.x, clean.x)                     # u = 0: the true path is unchanged
    meas = np.array(seen[:100])
    np.testing.assert_allclose(tr.info["x_measured"][:100], meas)
    resid = meas - tr.x[:100]
    assert np.std(resid[:, 0]) == pytest.approx(0.01 * np.pi, rel=0.25)
    assert np.std(resid[:, 1]) == pytest.approx(0.04, rel=0.25)
    seen.clear()
    tr2 = simulate(PEND.plant(), Rec(), [0.1, 0.0], **kw)
    np.testing.assert_array_equal(tr.info["x_measured"], tr2.info["x_measured"])
    with pytest.raises(SolcasadiError, match="noise"):
        simulate(PEND.plant(), Rec(), [0.1, 0.0], duration=0.1, noise=[-1.0, 0.0])


def test_savitzky_golay_weights_are_exact_on_polynomials_and_scale_the_noise_as_predicted():
    """Order <= 2 is the least-squares line; order q is exact on degree-q polynomials; the noise of
    the estimate is ‖a‖ σ / h for the sample coefficients a (independent noise), which follows from σ."""
    from scipy.signal import savgol_coeffs
    for w in (4, 20):
        np.testing.assert_allclose(slope_weights(w, 1), slope_weights(w, 2), atol=1e-15)
        np.testing.assert_allclose(-np.cumsum(savgol_coeffs(w + 1, 2, deriv=1, use="dot"))[:-1],
                                   slope_weights(w), atol=1e-12)
    w, q, h = 30, 4, 0.005
    c = slope_weights(w, q)
    assert c.sum() == pytest.approx(1.0) and c.min() < 0           # not a plain mean any more
    t = np.arange(w + 1) * h
    for poly in ([1.0, -2.0, 3.0, 0.5, 7.0], [0.0, 1.0, 0.0, -4.0, 0.0]):   # degree 4, value at centre
        x = np.polyval(poly, t - t.mean())
        assert c @ np.diff(x) / h == pytest.approx(poly[-2], rel=1e-9, abs=1e-9)
    with pytest.raises(SolcasadiError, match="order"):
        slope_weights(3, 4)
    sigma = 0.002
    rng = np.random.default_rng(5)
    e = rng.normal(scale=sigma, size=(20000, w + 1))
    est = np.diff(e, axis=1) @ c / h
    a = np.diff(np.r_[0.0, c, 0.0]) * -1
    assert np.std(est) == pytest.approx(np.linalg.norm(a) * sigma / h, rel=0.03)


def test_regulation_and_cost_are_judged_on_the_true_state():
    """Measurement noise is a sensor artefact: a plant held exactly at x_ref is regulated with cost 0,
    however noisy the measurement (σ = 20× the tolerance here)."""
    class Zero:
        def step(self, x):
            return np.zeros(1)

    tr = simulate(PEND.plant(), Zero(), [0.0, 0.0], duration=2.0, h=0.005, noise=1.0, noise_seed=0)
    from solcasadi.simulate import regulation
    assert np.abs(tr.info["x_measured"]).max() > 20 * PEND.tolerance
    assert regulation(tr, PEND.x_ref, PEND.tolerance) == (True, 0.0)
    assert tr.cost == 0.0 and np.all(tr.x == 0.0) and tr.stop == "timeout"
    r, _, tr2 = run_noisy(PEND, 0.05, seed=3, duration=1.5)
    errs = np.linalg.norm(tr2.x[tr2.t >= tr2.t[-1] - 1.0], axis=1)
    assert r["last_second_max_error"] == pytest.approx(errs.max())   # the summary reads the true state


def test_noise_aware_admission_estimates_the_noise_and_skips_samples_it_explains():
    st = PEND.settings.with_(derivative="smoothed", smooth_window=20, admit_noise=3.0, seed=0)
    sigma = np.array([0.004, 0.006])
    ctrl = SOLController(PEND.problem(), st)
    simulate(PEND.plant(), ctrl, [0.3, 0.0], duration=2.0, h=st.h, noise=sigma, noise_seed=1)
    sig_hat = 1.4826 * np.median(ctrl._d2[:ctrl._d2_n], axis=0) / np.sqrt(6.0)
    np.testing.assert_allclose(sig_hat, sigma, rtol=0.15)          # from the measurements alone
    nu = ctrl._noise_gain / st.h * np.linalg.norm(sig_hat)
    assert ctrl._noise_gain == pytest.approx(np.sqrt(12 / (20 * 21 * 22)), rel=1e-9)
    assert ctrl._noise_floor(np.zeros(2)) == pytest.approx(3.0 * nu, rel=0.02)
    plain = SOLController(PEND.problem(), st.with_(admit_noise=0.0))
    simulate(PEND.plant(), plain, [0.3, 0.0], duration=2.0, h=st.h, noise=sigma, noise_seed=1)
    assert ctrl.identifier.db.total_added < plain.identifier.db.total_added    # rest samples are skipped
    idf = OnlineIdentifier(1, 1, Identification(threshold=0.0, min_samples=1), FifoDatabase(capacity=10))
    idf.observe(np.array([1.0]), np.array([2.0]))
    idf.fit()
    assert not idf.observe(np.array([1.0]), np.array([2.5]), min_error=0.6)[0]   # error 0.5 < 0.6
    assert idf.observe(np.array([1.0]), np.array([2.7]), min_error=0.6)[0]
    with pytest.raises(SolcasadiError, match="admit_noise"):
        flat_settings(admit_noise=1.0, derivative="exact")


def test_law_filter_is_a_causal_least_squares_line():
    st = PEND.settings.with_(law_filter=10)
    ctrl = SOLController(PEND.problem(), st)
    c = ctrl._law_c
    k = np.arange(10.0)
    assert c @ (2.0 + 0.5 * k) == pytest.approx(2.0 + 0.5 * 9)     # exact on a ramp, at the newest sample
    assert np.sum(c ** 2) == pytest.approx((4 * 10 - 2) / (10 * 11))   # white-noise variance factor
    for i in range(12):
        ctrl.step(np.array([0.01 * i, 0.0]))
    assert ctrl._law_state(np.zeros(2)) == pytest.approx([0.11, 0.0])
    with pytest.raises(SolcasadiError, match="control.state_filter"):
        flat_settings(law_filter=-1)


def test_rms_state_scale_is_fixed_per_system():
    sc = state_scale(PEND)
    assert sc.shape == (2,) and np.all(sc > 0) and np.all(np.isfinite(sc))
    np.testing.assert_array_equal(sc, state_scale("pendulum"))        # cached, same for every caller
    assert np.all(sc < state_scale(PEND, "initial"))                  # a run is mostly near x_ref
    with pytest.raises(SolcasadiError, match="kind"):
        state_scale(PEND, "peak")


def test_zero_noise_adds_nothing_and_the_noise_options_really_act():
    """σ = 0 through run_noisy is the noise-free run sample by sample; the noise settings
    (smoothed derivative, noise-aware admission, law filter) are switched on by run_noisy's
    default and change the run, which still regulates without noise."""
    from solcasadi.runs import run_learning
    _, _, t0 = run_noisy(PEND, 0.0, seed=0, settings=PEND.settings)
    _, _, t1 = run_learning(PEND, seed=0)
    np.testing.assert_array_equal(t0.x, t1.x)
    r2, c2, t2 = run_noisy(PEND, 0.0, seed=0)
    s = c2.settings
    assert s.derivative.kind == "smoothed" and s.identification.admit_noise > 0 and s.control.state_filter >= 2
    assert t2.x.shape == t1.x.shape and not np.allclose(t2.x, t1.x)
    assert r2["regulated"], r2


def test_noisy_run_at_0p1_percent_regulates_with_the_noise_default():
    r, ctrl, tr = run_noisy(PEND, 0.001, seed=0)
    assert r["regulated"], r
    assert ctrl.settings.derivative.kind == "smoothed"


def test_events_switch_the_plant():
    fp = faulted_plant(PEND, "gain")

    class Const:
        def step(self, x):
            return np.array([0.1])

    tr = simulate(PEND.plant(), Const(), [0.0, 0.0], duration=0.2, h=0.005, events=[(0.1, fp)])
    ref = simulate(PEND.plant(), Const(), [0.0, 0.0], duration=0.1, h=0.005)
    np.testing.assert_allclose(tr.x[:21], ref.x)
    assert tr.info["events"][0][0] == pytest.approx(0.1)
    # after the switch ẋ2 follows 20u instead of 40u
    xd_after = (tr.x[-1] - tr.x[-2]) / 0.005
    assert xd_after[1] < 40 * 0.1 * 0.75
    with pytest.raises(SolcasadiError, match="event"):
        simulate(PEND.plant(), Const(), [0.0, 0.0], duration=0.1, events=[(0.05, "plant")])


def test_mass_fault_is_reidentified_and_regulated():
    r, ctrl, tr = run_fault(PEND, "mass", seed=0)
    assert r["regulated"], r
    assert r["B_identified_before"][1] == pytest.approx(40.0, rel=0.01)
    assert r["B_identified_end"][1] == pytest.approx(20.0, rel=0.02)


def test_forgetting_clears_the_database_on_a_persistent_error():
    rng = np.random.default_rng(0)
    idf = OnlineIdentifier(1, 2, Identification(threshold=0.0, min_samples=10, forgetting=Forgetting(tol=0.2, after=5)),
                           FifoDatabase(capacity=50))
    for _ in range(30):
        th = rng.normal(size=2)
        idf.observe(th, np.array([2.0 * th[0] + th[1]]))
        idf.fit()
    np.testing.assert_allclose(idf.Xi, [[2.0, 1.0]], atol=1e-9)
    for _ in range(40):
        th = rng.normal(size=2)
        idf.observe(th, np.array([-3.0 * th[0] + th[1]]))
        idf.fit()
    assert idf.forgets >= 1
    np.testing.assert_allclose(idf.Xi, [[-3.0, 1.0]], atol=1e-9)


def test_input_bounds_hold_for_both_saturated_laws():
    for sat in ("clip", "tanh"):
        r, ctrl, tr = run_limited(PEND, 1.0, seed=0, saturation=sat, duration=3.0)
        assert np.abs(tr.u).max() <= 1.0 + 1e-12
    pr = SOLProblem(B.linear(1), 1, np.eye(1), 1.0, u_min=-2.0, u_max=2.0)
    u = np.array([-100.0, -1e-3, 0.0, 1e-3, 1.9, 100.0])
    t = np.array([pr.saturate_tanh(np.array([v]))[0] for v in u])
    assert np.all(np.abs(t) <= 2.0) and np.all(np.diff(t) > 0)
    assert t[3] == pytest.approx(1e-3, rel=1e-6)           # slope 1 at the centre
    with pytest.raises(SolcasadiError, match="saturation"):
        flat_settings(saturation="soft")


def _toy_system():
    """A 3-state system built inline (not registered), to check the measurements are generic in n."""
    import casadi as ca
    from solcasadi.systems.base import System

    def dyn(x, u):
        return ca.vertcat(-x[0] + x[1], -x[1] + 0.5 * ca.sin(x[0]) + u[0], -2 * x[2] + x[0] * x[1])

    return System(name="toy3", n=3, m=1, dynamics=dyn,
                  make_bases=lambda: B.constant(3) + B.linear(3) + B.sin(3) + B.cross(3),
                  Q=np.eye(3), R=np.array([1.0]), gamma=0.1, x_ref=np.zeros(3),
                  initial_low=np.array([-1.0, -1.0, 0.0]), initial_high=np.array([1.0, 1.0, 0.0]),
                  domain_low=-20 * np.ones(3), domain_high=20 * np.ones(3), tolerance=0.05, duration=2.0,
                  settings=PEND.settings.with_(explore_amplitude=0.5))


def test_measurements_are_generic_in_the_system():
    s = _toy_system()
    np.testing.assert_allclose(state_scale(s, "initial"), [1.0, 1.0, 0.05])    # a point interval falls back
    r, _, tr = run_noisy(s, 0.01, seed=0, duration=1.0)
    assert tr.x.shape[1] == 3 and tr.info["x_measured"].shape == tr.x.shape
    r, _, _ = run_fault(s, "gain", seed=0, t_fault=0.5, duration=1.0)
    assert r["B_true_after"] == pytest.approx([0.0, 0.5, 0.0])
    r, _, tr = run_limited(s, 0.3, seed=0, duration=1.0)
    assert np.abs(tr.u).max() <= 0.3 + 1e-12
    with pytest.raises(SolcasadiError, match="pendulum only"):
        faulted_plant(s, "mass")


def test_robustness_cli_errors_are_one_line(capsys):
    from solcasadi.cli import main
    for argv in (["robustness", "noise", "nosuchsystem"], ["robustness", "limits", "pendulum", "--bound", "-1"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("solcasadi: error:")


def test_robustness_takes_a_user_file():
    from solcasadi.robustness import limits_sweep
    import os
    spec = os.path.join(os.path.dirname(__file__), "..", "examples", "systems", "mass_spring_damper.py") + ":system"
    res = limits_sweep(spec, [5.0], seeds=1, saturations=("clip",))
    assert res["system"] == "mass_spring_damper" and len(res["table"]) == 1
