"""Export a learned controller to CasADi and python-control.

* :func:`model_function` — the identified model ẋ = ΞΘ(x − x_ref, u) as a
  ``casadi.Function`` (x, u) -> ẋ with Ξ baked in: a fast callable right-hand
  side (what pysindy issue #538 asks for), differentiable, code-generatable.
* :func:`control_function` — the frozen feedback x -> u of the controller's law
  (continuous or sampled-data; saturated as the controller saturates),
  :func:`value_function_casadi` — x -> V(x).
* :func:`model_iosys` — the identified model as a python-control
  ``NonlinearIOSystem`` (inputs u, states = outputs = x).
* :func:`latex` — identified equations and V(x) as one LaTeX ``aligned``
  block in the paper's number format (3 decimals, ``-19.600\\sin(x_{1})``,
  ``\\sin^{2}(x_{1})``), from :mod:`solcasadi.readable` with ``latex=True``.
* :func:`closed_loop_iosys` — the closed loop ẋ = f(x, k(x) + v) with the
  frozen law k, as a ``NonlinearIOSystem`` with input v (an additive input
  disturbance, 0 for the autonomous loop) and outputs [x; u].  f is the
  identified model by default, or any plant (x, u) -> ẋ given as a
  ``casadi.Function``.  This is the continuous-time idealisation (no sampling,
  P and Ξ frozen at export; with the sampled-data law, its gain applied
  continuously).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .controller import SOLController
from .exceptions import ArgumentError, DimensionError

__all__ = ["model_function", "control_function", "value_function_casadi", "model_iosys", "closed_loop_iosys",
           "latex"]


def _check(ctrl):
    if not isinstance(ctrl, SOLController):
        raise ArgumentError(f"ctrl must be a SOLController, got {type(ctrl).__name__}")
    return ctrl.problem


def model_function(ctrl: SOLController, name: str = "sol_model") -> ca.Function:
    """The identified model (x, u) -> ẋ, in the original (unshifted) state, Ξ as constants."""
    pr = _check(ctrl)
    x, u = ca.SX.sym("x", pr.n), ca.SX.sym("u", pr.m)
    xdot = pr.model(x - ca.DM(pr.x_ref), u, ca.DM(ctrl.Xi))
    return ca.Function(name, [x, u], [xdot], ["x", "u"], ["xdot"])


def _saturated(pr, ctrl, u):
    lo, hi = pr.u_min, pr.u_max
    if ctrl.settings.control.saturation == "tanh":
        out = []
        for j in range(pr.m):
            if np.isfinite(lo[j]) and np.isfinite(hi[j]):
                c, r = 0.5 * (lo[j] + hi[j]), 0.5 * (hi[j] - lo[j])
                out.append(c + r * ca.tanh((u[j] - c) / r))
            else:
                out.append(ca.fmin(ca.fmax(u[j], lo[j]), hi[j]))
        return ca.vertcat(*out)
    return ca.fmin(ca.fmax(u, ca.DM(lo)), ca.DM(hi))


def control_function(ctrl: SOLController, name: str = "sol_control") -> ca.Function:
    """The frozen feedback x -> u with the current P and Ξ, saturated as the controller saturates (no exploration).

    The controller's law: with an RK4 P update, u = −R⁻¹ Φ'P ∂Φ/∂x W_j Φ (an SX function);
    with the sampled-data law, u = −K(P)Φ of the hold interval ``control_every``·h, with the
    zero-order hold of the model at x (an MX function, :func:`solcasadi.sampled.law_function`).
    """
    pr = _check(ctrl)
    s = ctrl.settings
    if s.p_update.kind == "sampled":
        from .sampled import law_function
        x = ca.MX.sym("x", pr.n)
        u = law_function(pr, s.control_every * s.h, ctrl.P, ctrl.Xi)(x - ca.DM(pr.x_ref))
    else:
        x = ca.SX.sym("x", pr.n)
        u = pr.control(x - ca.DM(pr.x_ref), ca.DM(ctrl.P), ca.DM(ctrl.Xi))
    return ca.Function(name, [x], [_saturated(pr, ctrl, u)], ["x"], ["u"])


def value_function_casadi(ctrl: SOLController, name: str = "sol_value") -> ca.Function:
    """x -> V(x) = Φ(x − x_ref)' P Φ(x − x_ref) with the current P."""
    pr = _check(ctrl)
    x = ca.SX.sym("x", pr.n)
    return ca.Function(name, [x], [pr.value(x - ca.DM(pr.x_ref), ca.DM(ctrl.P))], ["x"], ["V"])


def _names(prefix, k):
    return [f"{prefix}[{i}]" for i in range(k)]


def model_iosys(ctrl: SOLController, name: str = "sol_model"):
    """The identified model as ``control.NonlinearIOSystem`` (continuous time, outputs = states)."""
    import control
    pr = _check(ctrl)
    f = model_function(ctrl, name)

    def upd(t, x, u, params):
        return np.asarray(f(x, u)).ravel()

    return control.nlsys(upd, None, inputs=_names("u", pr.m), states=_names("x", pr.n),
                         outputs=_names("x", pr.n), name=name)


def closed_loop_iosys(ctrl: SOLController, plant: ca.Function | None = None, name: str = "sol_closed_loop"):
    """The frozen closed loop as ``control.NonlinearIOSystem``: input v (added to u), outputs [x; u].

    Parameters
    ----------
    plant : casadi.Function, optional
        (x, u) -> ẋ of the plant to close the loop on; default the identified model.
    """
    import control
    pr = _check(ctrl)
    if plant is None:
        plant = model_function(ctrl)
    elif not isinstance(plant, ca.Function):
        raise ArgumentError(f"plant must be a casadi.Function (x, u) -> xdot, got {type(plant).__name__}")
    elif (plant.size1_in(0), plant.size1_in(1)) != (pr.n, pr.m):
        raise DimensionError(f"plant must take x of {pr.n} and u of {pr.m} entries, got "
                             f"{plant.size1_in(0)} and {plant.size1_in(1)}")
    k = control_function(ctrl)
    x, v = ca.MX.sym("x", pr.n), ca.MX.sym("v", pr.m)       # MX: k may be the sampled law's MX function
    u = k(x) + v
    F = ca.Function(f"{name}_f", [x, v], [plant(x, u), ca.vertcat(x, u)])

    def upd(t, xx, vv, params):
        return np.asarray(F(xx, vv)[0]).ravel()

    def out(t, xx, vv, params):
        return np.asarray(F(xx, vv)[1]).ravel()

    return control.nlsys(upd, out, inputs=_names("v", pr.m), states=_names("x", pr.n),
                         outputs=_names("x", pr.n) + _names("u", pr.m), name=name)


def latex(ctrl: SOLController, precision: int = 3) -> str:
    """The identified model and V(x) as a LaTeX ``aligned`` block (paste inside ``\\begin{equation}``)."""
    _check(ctrl)
    eqs = [e.replace(" = ", " &= ", 1) for e in ctrl.equations(precision, latex=True)]
    v = ctrl.value_function(precision, latex=True).replace("V(x) = ", "V(x) &= ", 1)
    return "\\begin{aligned}\n" + " \\\\\n".join(eqs + [v]) + "\n\\end{aligned}"
