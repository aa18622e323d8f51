"""SOLSettings: one line per bad field naming it and its rule, fields grouped and documented."""

import ast
import inspect
from dataclasses import fields

import numpy as np
import pytest

import solcasadi as sc
from solcasadi import settings as st
from solcasadi.controller import SOLSettings as FromController


def test_one_class_under_both_import_paths():
    assert FromController is sc.SOLSettings is st.SOLSettings


def test_a_bad_value_names_the_field_and_its_rule_in_one_line():
    with pytest.raises(sc.ParameterError) as e:
        sc.SOLSettings(h=0)
    assert str(e.value) == "h must be a finite number > 0, got 0"


def test_a_wrong_type_is_the_projects_type_error_naming_the_field():
    with pytest.raises(sc.ArgumentError) as e:
        sc.SOLSettings(h="0.005")
    assert isinstance(e.value, TypeError) and isinstance(e.value, sc.SolcasadiError)
    assert str(e.value) == "h must be a number, got str '0.005'"


@pytest.mark.parametrize("field, value, error", [
    ("control_every", 2.0, sc.ArgumentError), ("capacity", 0, sc.ParameterError),
    ("threshold", -0.1, sc.ParameterError), ("ridge", np.nan, sc.ParameterError),
    ("derivative", "central", sc.ParameterError), ("saturation", None, sc.ArgumentError),
    ("model_class", "quadratic", sc.ParameterError), ("model_class_until", 0, sc.ParameterError),
    ("model_class_until", 1.5, sc.ArgumentError), ("weight_metric", "mahalanobis", sc.ParameterError),
    ("explore_episodes", 1, sc.ArgumentError), ("law_filter", 1, sc.ParameterError),
    ("p_limit", np.inf, sc.ParameterError), ("seed", True, sc.ArgumentError)])
def test_every_kind_of_bad_field_gives_one_line(field, value, error):
    with pytest.raises(error) as e:
        sc.SOLSettings(**{field: value})
    msg = str(e.value)
    assert msg.startswith(f"{field} must be ") and msg.endswith(repr(value)) and "\n" not in msg


def test_two_bad_fields_give_two_lines_and_a_cross_rule_does_not_echo_a_bad_field():
    with pytest.raises(sc.ParameterError) as e:
        sc.SOLSettings(h=-1.0, capacity=0)       # min_samples <= capacity is not checked against a bad capacity
    assert str(e.value).splitlines() == ["h must be a finite number > 0, got -1.0",
                                         "capacity must be an integer >= 1, got 0"]
    with pytest.raises(sc.ParameterError) as e:
        sc.SOLSettings(min_samples=500, capacity=100)
    assert str(e.value) == "min_samples must be <= capacity (100), got 500"


def test_allowed_values_come_from_the_constants():
    for field, values in (("derivative", st.DERIVATIVES), ("saturation", st.SATURATIONS),
                          ("model_class", st.MODEL_CLASSES), ("weight_metric", st.WEIGHT_METRICS)):
        for v in values:
            assert getattr(sc.SOLSettings(**{field: v}), field) == v
        with pytest.raises(sc.ParameterError, match=f"^{field} must be one of \\{{'"):
            sc.SOLSettings(**{field: values[0] + "x"})
        assert "{" + ", ".join(repr(v) for v in values) + "}" in sc.SOLSettings.__doc__
    from solcasadi.codegen import support
    assert set(support.C_DERIVATIVES) == set(st.DERIVATIVES) - {"smoothed"}
    assert support.C_SATURATIONS == st.SATURATIONS


def test_fields_are_grouped_ruled_and_documented_in_the_class_body():
    names = [f.name for f in fields(sc.SOLSettings)]
    assert names == [n for group in st.GROUPS.values() for n in group] == list(st._RULES)
    assert {n for n, *_ in st._CROSS} <= set(names)
    body = ast.parse(inspect.getsource(st)).body
    cls = next(n for n in body if isinstance(n, ast.ClassDef) and n.name == "SOLSettings").body
    documented = [a.target.id for a, b in zip(cls, cls[1:]) if isinstance(a, ast.AnnAssign)
                  and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)]
    assert documented == names                   # a docstring under every field
    for n in names:                              # and the class docstring's overview names every field
        assert f"``{n}``" in sc.SOLSettings.__doc__


def test_the_removed_levers_are_gone_and_their_names_say_what_replaces_them():
    names = {f.name for f in fields(sc.SOLSettings)}
    for gone in ("prior_weight", "explore_floor", "probe_time", "explore_amplitude_later",
                 "early_model", "early_samples"):
        assert gone not in names
        for make in (lambda: sc.SOLSettings(**{gone: 0}), lambda: sc.SOLSettings().with_(**{gone: 0})):
            with pytest.raises(sc.ArgumentError, match=f"^SOLSettings has no field {gone}: (renamed|replaced|removed)"):
                make()
    with pytest.raises(sc.ArgumentError, match="early_model: renamed model_class"):
        sc.SOLSettings(h=0.01, early_model="odd")
    with pytest.raises(sc.ParameterError, match="unknown SOLSettings"):
        sc.SOLSettings().with_(lamda=0.1)
    assert sc.SOLSettings(0.01, 4).control_every == 4        # positional fields still work
    assert list(inspect.signature(sc.SOLSettings).parameters)[:2] == ["h", "control_every"]
