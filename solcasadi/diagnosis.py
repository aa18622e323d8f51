"""Why a run was not regulated, in one line that names what addresses it.

:func:`diagnose` reads a finished run: its trajectory (where it stopped, the inputs
applied, the prediction errors the controller recorded) and the controller's counters
(fits, capped and reset P updates).  It returns None for a regulated run and otherwise
the first reason that applies, in this order:

1. **left D before the first fit**: the plant moved out of the domain before the
   database held ``identification.min_samples`` samples; the plant is faster than the
   settings assume (the time scale they were derived from).
2. **left D / diverged after fits**: the learned model did not hold the plant.
3. **saturated**: the input was at a bound in at least :data:`SATURATED` of the samples.
4. **P updates capped or reset**: at least :data:`CAPPED` of the P updates were capped,
   or P was reset to P₀ at least once (the P-ODE was stiff for the control rate).
5. **prediction error**: the model's relative prediction error over the last second stayed
   above :data:`PREDICTION_ERROR`.
6. **not settled**: the state did not stay within the tolerance for the last second.

Reasons 3–5 are also appended after reasons 1, 2 and 6 when they hold.  The rules and
their messages are part of the JSON contract (docs/contract.md).
"""

from __future__ import annotations

import numpy as np

from .exceptions import SolcasadiError

__all__ = ["diagnose", "SATURATED", "CAPPED", "PREDICTION_ERROR"]

#: Fraction of samples with the input at a bound above which a run is called saturated.
SATURATED = 0.5
#: Fraction of P updates capped above which they are called mostly capped.
CAPPED = 0.5
#: Median relative prediction error ‖ẋ − ΞΘ‖/‖ẋ‖ over the last second above which the model is called poor.
PREDICTION_ERROR = 0.2


def _saturated_fraction(traj, u_min, u_max) -> float:
    if traj.u.size == 0:
        return 0.0
    lo, hi = np.asarray(u_min, float), np.asarray(u_max, float)
    tol = 1e-9 * np.maximum(1.0, np.abs(np.where(np.isfinite(hi), hi, lo)))
    at = (np.isfinite(hi) & (traj.u >= hi - tol)) | (np.isfinite(lo) & (traj.u <= lo + tol))
    return float(np.mean(np.any(at, axis=1)))


def _relative_error(traj, h: float) -> float | None:
    """Median ‖ẋ − ΞΘ‖/max(‖Δx/h‖, 10⁻³) over the last second (None without recorded errors)."""
    if traj.pred_error is None or len(traj.t) < 3:
        return None
    e = np.asarray(traj.pred_error, float)[1:]
    xd = np.linalg.norm(np.diff(traj.x, axis=0), axis=1) / h
    last = traj.t[1:] >= traj.t[-1] - 1.0
    r = e[last] / np.maximum(xd[last], 1e-3)
    r = r[np.isfinite(r)]
    return float(np.median(r)) if r.size else None


def diagnose(system, summary: dict, traj, controller=None) -> str | None:
    """The reason the run of ``summary`` was not regulated (None if it was).

    Parameters
    ----------
    system : solcasadi.System
        The system run (its bounds, reference, tolerance and time scale).
    summary : dict
        :func:`solcasadi.runs.trajectory_summary` of the run (``regulated``, ``stop``, ...).
    traj : solcasadi.Trajectory
        The run (its last episode).
    controller : SOLController, optional
        The controller that ran it (its counters and settings); None for LQR.
    """
    if summary["regulated"]:
        return None
    settings = controller.settings if controller is not None else None
    u_min, u_max = system.u_min, system.u_max
    h = float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 0.0
    t_end, steps = float(traj.t[-1]), len(traj.t) - 1
    extra = []
    if u_min is not None and u_max is not None:
        sat = _saturated_fraction(traj, u_min, u_max)
        if sat >= SATURATED:
            extra.append(f"the input was saturated {100 * sat:.0f}% of the time (bounds too tight for the law, "
                         "or exploration.amplitude too large)")
    if controller is not None:
        st = controller.stats
        n_up = max(1, st.control_updates)
        if st.capped_updates >= CAPPED * n_up:
            extra.append(f"most P updates were capped ({st.capped_updates} of {st.control_updates}): the P-ODE is "
                         "stiff at this control rate; lower p_update.speed or raise p_update.max_substeps")
        elif st.p_resets > 0:
            extra.append(f"P was reset to P0 {st.p_resets} times (implausible P updates): the model made the "
                         "P-ODE unstable")
        err = _relative_error(traj, h) if h > 0 else None
        if err is not None and err > PREDICTION_ERROR and controller.identifier.has_model:
            extra.append(f"the model's prediction error stayed at {100 * err:.0f}% of |ẋ| over the last second "
                         "(the bases may not represent the plant there, or the data were too few)")
    fits = controller.identifier.fits if controller is not None and controller.learning else None
    stop = summary.get("stop", "timeout")
    if stop in ("domain", "diverged") and fits == 0 and settings is not None:
        need = settings.identification.min_samples
        tau = _time_scale(system)
        hint = (f"set time_scale ≈ {tau:.3g} s (System field, --system-set time_scale={tau:.3g})" if tau
                else "give the System a smaller time_scale, or lower identification.min_samples and h")
        main = (f"left D at t = {t_end:.4g} s after {steps} samples, before the first fit ({need} samples): "
                f"the plant is faster than the settings assume; {hint}")
    elif stop in ("domain", "diverged"):
        what = "left D" if stop == "domain" else "diverged"
        after = f" after {fits} fits" if fits is not None else ""
        main = f"{what} at t = {t_end:.4g} s{after}: the {'learned model' if fits else 'policy'} did not hold the plant"
    elif extra:
        return "; ".join(extra)
    else:
        err = np.linalg.norm(np.asarray(summary["final_state"], float) - np.asarray(system.x_ref, float))
        main = (f"did not settle: |x - x_ref| = {err:.4g} at the end (t = {t_end:.4g} s); a longer run, "
                "more episodes or more exploration may help")
    return "; ".join([main] + extra)


def _time_scale(system) -> float | None:
    """The system's time scale estimated from its linearisation (None where that fails)."""
    try:
        from .suggest import estimate_time_scale
        return estimate_time_scale(system)
    except (SolcasadiError, RuntimeError, ValueError, np.linalg.LinAlgError):   # no linearisation: no number
        return None
