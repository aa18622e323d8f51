"""Bad input gets one clear error (or warning) that names the argument and the rule.

Nothing may escape from inside CasADi, and no ZeroDivisionError, AttributeError or
builtin comparison TypeError may reach the user.
"""

import warnings

import casadi as ca
import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B
from solcasadi.exceptions import (ArgumentError, BasisError, DimensionError,
                                  ParameterError)
from solcasadi.problem import collinear_bases
from conftest import flat_settings


def _pendulum_f():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("f", [x, u], [ca.vertcat(x[1], -19.6 * ca.sin(x[0]) - x[1] + 40 * u)])


def _controller(h=0.005):
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, np.eye(2), 1.0)
    return sc.SOLController(pr, flat_settings(h=h, explore_amplitude=0.5, explore_time=1.0))


def test_bases_that_vanish_at_the_reference_are_refused_with_the_fix():
    # without the constant every basis is 0 at x_ref, so W_jΦ(x) is 0 there
    pr = sc.SOLProblem(B.linear(2) + B.power(2, 2), 1, np.eye(2), 1.0)
    with pytest.raises(BasisError, match=r"bases.*B\.constant\(2\)"):
        sc.SOLController(pr)
    # with it the same problem is accepted
    sc.SOLController(sc.SOLProblem(B.constant(2) + B.linear(2) + B.power(2, 2), 1, np.eye(2), 1.0))


def test_collinear_bases_near_the_reference_are_found_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")                    # the problem builds silently; check reports the pair
        sc.SOLProblem(B.constant(1) + B.linear(1) + B.sin(1), 1, np.eye(1), 1.0)
    assert [p[:2] for p in collinear_bases(B.constant(1) + B.linear(1) + B.sin(1))] == [("x1", "sin(x1)")]
    # x and x³ are not collinear near 0 (1 - |cos| = 0.09)
    assert collinear_bases(B.constant(1) + B.linear(1) + B.power(1, 3)) == []
    pairs = collinear_bases(B.constant(2) + B.linear(2) + B.cos(2))
    assert {(a, b) for a, b, _ in pairs} == {("1", "cos(x1)"), ("1", "cos(x2)"), ("cos(x1)", "cos(x2)")}


def test_a_loop_sampled_at_another_period_than_the_settings_is_refused():
    plant = sc.Plant(_pendulum_f(), np.eye(2), 1.0)
    with pytest.raises(ParameterError, match=r"h=0\.01 .*settings\.h=0\.005"):
        sc.simulate(plant, _controller(0.005), [0.3, 0.0], 1.0, h=0.01)
    # without h the loop takes the controller's
    tr = sc.simulate(plant, _controller(0.01), [0.3, 0.0], 1.0)
    assert tr.t[1] == pytest.approx(0.01)


def test_settings_of_the_wrong_type_name_the_argument():
    pr = sc.SOLProblem(B.constant(2) + B.linear(2), 1, np.eye(2), 1.0)
    with pytest.raises(ArgumentError, match=r"settings must be a SOLSettings, got dict.*SOLSettings.from_dict"):
        sc.SOLController(pr, {"h": 0.005, "capacity": 100})
    with pytest.raises(TypeError):            # the project's type refines the builtin
        sc.SOLController(pr, "fast")


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(Q=np.eye(3)), DimensionError, r"Q must have shape \(2, 2\)"),
    (dict(Q=np.eye(2), R=[1.0, 2.0]), DimensionError, r"R must be a scalar, 1 diagonal"),
    (dict(Q=np.eye(2), x_ref=[0.0]), DimensionError, r"x_ref must have 2 entries"),
    (dict(Q=np.eye(2), gamma="0.1"), ParameterError, r"gamma must be a finite number"),
    (dict(Q=np.eye(2), substeps=0), ParameterError, r"substeps must be an int >= 1"),
])
def test_plant_arguments_are_checked_before_casadi_sees_them(kwargs, exc, match):
    args = dict(R=1.0)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        sc.Plant(_pendulum_f(), **args)


def test_plant_needs_a_casadi_function_of_x_and_u():
    with pytest.raises(ArgumentError, match=r"f must be a casadi\.Function"):
        sc.Plant(lambda x, u: x, np.eye(2), 1.0)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    with pytest.raises(DimensionError, match=r"f must return xdot of shape \(2, 1\)"):
        sc.Plant(ca.Function("f", [x, u], [x[0]]), np.eye(2), 1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(h=0), r"h \(sample period\) must be a finite number > 0, got 0"),
    (dict(h=-0.01), r"h \(sample period\) must be"),
    (dict(h="0.005"), r"h \(sample period\) must be"),
    (dict(duration=0), r"duration must be a finite number > 0"),
    (dict(duration="2"), r"duration must be a finite number > 0"),
])
def test_simulate_arguments_name_the_rule(kwargs, match):
    plant = sc.Plant(_pendulum_f(), np.eye(2), 1.0)
    args = dict(duration=1.0)
    args.update(kwargs)

    class Zero:                       # a controller without settings: any h > 0 is fine
        def step(self, x):
            return np.zeros(1)

    with pytest.raises(ParameterError, match=match):
        sc.simulate(plant, Zero(), [0.1, 0.0], **args)


def test_simulate_refuses_a_domain_of_the_wrong_size_and_a_controller_without_step():
    plant = sc.Plant(_pendulum_f(), np.eye(2), 1.0)
    with pytest.raises(DimensionError, match=r"domain lower bound must have 2 entries"):
        sc.simulate(plant, _controller(), [0.1, 0.0], 1.0, domain=([-1, -1, -1], [1, 1]))
    with pytest.raises(ArgumentError, match=r"controller must have a step\(x\) method"):
        sc.simulate(plant, object(), [0.1, 0.0], 1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(tol=-1), r"tol must be a finite number > 0, got -1"),
    (dict(tol=0.0), r"tol must be"),
    (dict(tol="0.1"), r"tol must be"),
    (dict(tol=0.1, hold=-1), r"hold must be a finite number >= 0"),
])
def test_regulation_arguments_name_the_rule(kwargs, match):
    plant = sc.Plant(_pendulum_f(), np.eye(2), 1.0)
    tr = sc.simulate(plant, _controller(), [0.1, 0.0], 0.1)
    with pytest.raises(ParameterError, match=match):
        sc.regulation(tr, [0.0, 0.0], **kwargs)
