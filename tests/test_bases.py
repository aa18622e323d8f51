"""Basis sets: builders, names, composition, Jacobians, errors."""

import casadi as ca
import numpy as np
import pytest

import solcasadi as sc
from solcasadi import bases as B


def test_paper_families_have_readable_names():
    phi = B.constant(3) + B.linear(3) + B.power(3, 2) + B.power(3, 3) + B.cross(3)
    assert phi.names == ["1", "x1", "x2", "x3", "x1^2", "x2^2", "x3^2", "x1^3", "x2^3", "x3^3",
                         "x1*x2", "x1*x3", "x2*x3"]
    assert (B.sin(2) + B.cos(2)).names == ["sin(x1)", "sin(x2)", "cos(x1)", "cos(x2)"]
    assert B.sin(3, which=[2]).names == ["sin(x3)"]


def test_monomial_names_and_merges_like_the_families():
    b = B.monomial(3, (1, 0, 2), (0, 1, 1), (2, 0, 0))
    assert b.names == ["x1*x3^2", "x2*x3", "x1^2"]
    x = B.state(3)
    f = ca.Function("f", [x], [b.phi])
    assert np.allclose(np.array(f([2.0, 3.0, 5.0])).ravel(), [50.0, 15.0, 4.0])
    # the same monomials as power and cross: dropped as duplicates on composition
    assert (B.cross(3) + B.power(3, 2) + b).p == 3 + 3 + 1
    with pytest.raises(sc.BasisError, match="3 ints >= 0, not all 0"):
        B.monomial(3, (1, 0))
    with pytest.raises(sc.BasisError, match="not all 0"):
        B.monomial(3, (0, 0, 0))
    with pytest.raises(sc.BasisError, match="3 ints >= 0"):
        B.monomial(3, (1, -1, 0))
    with pytest.raises(sc.BasisError, match="at least one"):
        B.monomial(3)


def test_composition_drops_duplicates_first_wins():
    a = B.constant(2) + B.linear(2)
    b = B.linear(2) + B.sin(2) + B.power(2, 1) + B.constant(2)
    phi = a + b
    assert phi.names == ["1", "x1", "x2", "sin(x1)", "sin(x2)"]
    x = B.state(2)
    # x1*x2 written by hand is the cross term
    assert (B.cross(2) + B.custom([x[0] * x[1]])).p == 1


def test_custom_expressions_and_foreign_symbols():
    x = B.state(2)
    c = B.custom([x[0] * ca.cos(x[1])])
    assert c.names == ["(x1*cos(x2))"]
    y = ca.SX.sym("y", 2)
    d = B.custom([ca.sin(y[1])], names=["s"], x=y)
    xv = np.array([0.3, -1.2])
    assert float(d.function()(xv)) == pytest.approx(np.sin(-1.2), rel=1e-15)
    # a custom basis written in state(3) that only uses x1 keeps dimension 3
    x3 = B.state(3)
    assert B.custom([x3[0] ** 4]).n == 3


def test_jacobian_matches_central_differences():
    x = B.state(3)
    phi = B.monomials(3, [0, 1, 2, 3]) + B.cross(3) + B.sin(3) + B.cos(3) + B.custom([ca.exp(x[0]) * x[2]])
    J = ca.Function("J", [x], [phi.jacobian])
    f = phi.function()
    rng = np.random.default_rng(1)
    for _ in range(5):
        xv = rng.normal(size=3)
        num = np.column_stack([(f(xv + e).full() - f(xv - e).full()).ravel() / 2e-6
                               for e in np.eye(3) * 1e-6])
        np.testing.assert_allclose(J(xv).full(), num, rtol=1e-6, atol=1e-6)


def test_linear_terms_found_anywhere():
    phi = B.sin(2) + B.linear(2, ) + B.constant(2)
    assert phi.linear_indices() == [2, 3]
    x = B.state(2)
    swapped = B.custom([x[1]]) + B.constant(2) + B.custom([x[0]])
    assert swapped.linear_indices() == [2, 0]


def test_missing_linear_term_is_refused_clearly():
    with pytest.raises(sc.BasisError, match=r"lack the linear term.*x2"):
        (B.constant(2) + B.power(2, 1, which=[0]) + B.sin(2)).linear_indices()
    with pytest.raises(ValueError):   # BasisError refines ValueError
        sc.SOLProblem(B.constant(2) + B.sin(2), 1, np.eye(2), 1.0)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True])
def test_bad_dimension(bad):
    with pytest.raises(sc.SolcasadiError):
        B.linear(bad)


def test_bad_custom_inputs():
    with pytest.raises(sc.BasisError, match="cannot tell which state"):
        B.custom([ca.SX.sym("z") ** 2])
    with pytest.raises(sc.ArgumentError):
        B.custom([1.0])
    with pytest.raises(sc.BasisError, match="same state dimension|dimension"):
        B.linear(2) + B.linear(3)
    with pytest.raises(sc.BasisError, match="names"):
        B.custom([B.state(2)[0] ** 2], names=["a", "b"])


def test_value_function_names_merge_like_terms():
    phi = B.linear(2) + B.cross(2) + B.power(2, 2)
    assert phi.names == ["x1", "x2", "x1*x2", "x1^2", "x2^2"]
    P = np.zeros((5, 5))
    P[0, 2] = P[2, 0] = 0.5      # x1 * (x1*x2) = x1^2*x2
    P[1, 4] = 1.0                # x2 * x2^2 = x2^3
    P[4, 1] = 1.0
    P[3, 2] = 0.25               # x1^2 * x1*x2 = x1^3*x2, from one triangle only
    terms = dict((name, c) for c, name in sc.readable.value_terms(phi, P, tol=1e-12))
    assert terms == {"x1^2*x2": 1.0, "x2^3": 2.0, "x1^3*x2": 0.25}
