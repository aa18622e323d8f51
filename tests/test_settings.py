"""SOLSettings and its components: validation in one line per bad field, names (dotted, flat, removed), forms."""

import ast
import inspect
import json
from dataclasses import fields

import numpy as np
import pytest

import solcasadi as sc
from solcasadi import settings as S


def test_a_bad_value_names_the_field_and_its_rule_in_one_line():
    with pytest.raises(sc.ParameterError) as e:
        S.SOLSettings(h=0)
    assert str(e.value) == "h must be a finite number > 0, got 0"
    with pytest.raises(sc.ParameterError) as e:
        S.Identification(threshold=-0.1)
    assert str(e.value) == "identification.threshold must be a finite number >= 0, got -0.1"


def test_a_wrong_type_is_the_projects_type_error_naming_the_field():
    with pytest.raises(sc.ArgumentError) as e:
        S.SOLSettings(h="0.005")
    assert isinstance(e.value, TypeError) and isinstance(e.value, sc.SolcasadiError)
    assert str(e.value) == "h must be a number, got str '0.005'"
    with pytest.raises(sc.ArgumentError, match=r"^database must be FifoDatabase or DecayingDatabase, got RK4"):
        S.SOLSettings(database=S.RK4())


@pytest.mark.parametrize("make, name, value, error", [
    (S.SOLSettings, "control_every", 2.0, sc.ArgumentError), (S.FifoDatabase, "capacity", 0, sc.ParameterError),
    (S.Identification, "ridge", np.nan, sc.ParameterError), (S.ControlLaw, "saturation", None, sc.ArgumentError),
    (S.Identification, "model_class", "quadratic", sc.ParameterError),
    (S.Identification, "row_weight", 0.0, sc.ParameterError), (S.Exploration, "every_episode", 1, sc.ArgumentError),
    (S.ControlLaw, "state_filter", 0, sc.ParameterError), (S.SOLSettings, "seed", True, sc.ArgumentError),
    (S.RK4, "speed", np.inf, sc.ParameterError), (S.SampledData, "warm_time", -1.0, sc.ParameterError),
    (S.Smoothed, "window", 0, sc.ParameterError), (S.Forgetting, "after", 0, sc.ParameterError)])
def test_every_kind_of_bad_field_gives_one_line(make, name, value, error):
    with pytest.raises(error) as e:
        make(**{name: value})
    msg = str(e.value)
    prefix = "" if make is S.SOLSettings else make.name + "."
    assert msg.startswith(f"{prefix}{name} must be ") and msg.endswith(repr(value)) and "\n" not in msg


def test_two_bad_fields_give_two_lines_and_cross_rules_name_both_sides():
    with pytest.raises(sc.ParameterError) as e:
        S.SOLSettings(h=-1.0, control_every=0)
    assert str(e.value).splitlines() == ["h must be a finite number > 0, got -1.0",
                                         "control_every must be an integer >= 1, got 0"]
    with pytest.raises(sc.ParameterError) as e:
        S.SOLSettings(identification=S.Identification(min_samples=500), database=S.FifoDatabase(capacity=100))
    assert str(e.value) == "identification.min_samples must be <= the database's 100 samples, got 500"
    with pytest.raises(sc.ParameterError, match="admit_noise must be 0 with a Measured derivative"):
        S.SOLSettings(identification=S.Identification(admit_noise=3.0), derivative=S.Measured())


def test_the_allowed_values_come_from_the_constants():
    for comp, name, values in ((S.ControlLaw, "saturation", S.SATURATIONS),
                               (S.Identification, "model_class", S.MODEL_CLASSES)):
        for v in values:
            assert getattr(comp(**{name: v}), name) == v
        with pytest.raises(sc.ParameterError, match=f"^{comp.name}.{name} must be one of \\{{'"):
            comp(**{name: values[0] + "x"})
    assert sorted(c.kind for c in S.COMPONENTS["derivative"]) == sorted(S.DERIVATIVES)


def test_every_field_of_every_component_has_a_docstring_under_it():
    body = ast.parse(inspect.getsource(S)).body
    classes = {n.name: n.body for n in body if isinstance(n, ast.ClassDef)}
    for cls in [S.SOLSettings, S.Forgetting] + [c for variants in S.COMPONENTS.values() for c in variants]:
        stmts = classes[cls.__name__]
        documented = [a.target.id for a, b in zip(stmts, stmts[1:]) if isinstance(a, ast.AnnAssign)
                      and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
                      and isinstance(b.value.value, str)]
        assert documented == [f.name for f in fields(cls)], cls.__name__
        assert cls.__doc__ and cls.__doc__.strip()


def test_dotted_and_flat_names_reach_the_same_settings():
    s = S.SOLSettings()
    assert s.with_(**{"identification.ridge": 1e-3}) == s.with_(ridge=1e-3)
    assert s.with_(**{"identification.ridge": 1e-3}).identification.ridge == 1e-3
    assert s.with_(law="sampled").p_update == S.SampledData()
    assert s.with_(law="sampled", p_speed=10.0).p_update == S.SampledData(speed=10.0)
    assert s.with_(decay_samples=5000).database == S.DecayingDatabase(memory=5000)
    assert s.with_(decay_samples=5000).with_(decay_samples=0).database == S.FifoDatabase(capacity=5000)
    assert s.with_(derivative="smoothed", smooth_window=20).derivative == S.Smoothed(window=20)
    assert s.with_(weight_sigma=1.2).identification.row_weight == 1.2
    assert s.with_(weight_sigma=1.2).with_(weight_sigma=0).identification.row_weight is None
    assert s.with_(law_filter=0).control.state_filter == 1
    f = s.with_(forget_tol=0.2, forget_after=5, forget_explore=1.0).identification.forgetting
    assert f == S.Forgetting(tol=0.2, after=5, explore_time=1.0)
    assert s.with_(forget_tol=0.2).with_(forget_tol=0).identification.forgetting is None
    assert s.with_(p_update=S.SampledData(warm_time=1.0)).p_update.warm_time == 1.0
    # the flat name of a variant's field the current variant lacks: said, not ignored
    with pytest.raises(sc.ParameterError, match="p_substeps is a field of RK4, but this p_update is SampledData"):
        s.with_(law="sampled", p_substeps=4)
    with pytest.raises(sc.ParameterError, match="forgetting, which is off"):
        s.with_(forget_after=5)


def test_unknown_names_get_a_did_you_mean_and_removed_names_their_replacement():
    with pytest.raises(sc.ParameterError, match=r"unknown setting 'ridg'; did you mean 'ridge'"):
        S.SOLSettings().with_(ridg=1e-3)
    with pytest.raises(sc.ParameterError, match=r"did you mean 'identification.threshold'"):
        S.SOLSettings().with_(**{"identification.treshold": 0.1})
    for gone in ("sample_every", "p_method", "model_class_until", "weight_metric", "p_limit",
                 "early_model", "prior_weight"):
        with pytest.raises(sc.ParameterError, match=f"^setting '{gone}' is (removed|renamed)"):
            S.SOLSettings().with_(**{gone: 0})
    with pytest.raises(sc.ArgumentError, match="^SOLSettings has no field 'threshold': it is identification.threshold"):
        S.SOLSettings(threshold=0.1)
    with pytest.raises(sc.ArgumentError, match="^SOLSettings has no field 'p_method': removed"):
        S.SOLSettings(p_method="exact")
    assert S.SOLSettings(0.01, 4).control_every == 4        # positional loop fields still work


def test_nested_form_round_trips_through_json_and_names_its_version():
    s = S.SOLSettings(h=0.001, control_every=10, database=S.DecayingDatabase(memory=5000),
                      identification=S.Identification(model_class="odd", row_weight=1.2,
                                                      forgetting=S.Forgetting(tol=0.3)),
                      derivative=S.Smoothed(window=12), p_update=S.SampledData(speed=10.0, warm_time=5.0))
    d = json.loads(json.dumps(s.as_dict()))
    assert d["version"] == S.SETTINGS_VERSION
    assert d["database"] == {"kind": "decaying", "memory": 5000}
    assert d["identification"]["forgetting"] == {"tol": 0.3, "after": 20, "explore_time": 0.0}
    assert S.SOLSettings.from_dict(d) == s
    with pytest.raises(sc.ParameterError, match="p_update kind 'exact' is not one of"):
        S.SOLSettings.from_dict({**d, "p_update": {"kind": "exact"}})


def test_flat_form_of_06_is_migrated_and_a_removed_lever_in_use_refused():
    old = {"h": 0.001, "control_every": 10, "threshold": 0.05, "capacity": 5000, "min_samples": 200,
           "law": "sampled", "p_substeps": 2, "p_max_substeps": 8, "p_speed": 10.0, "p_warm_time": 5.0,
           "p_warm_step": 2.5, "decay_samples": 5000, "weight_sigma": 1.2, "weight_metric": "Q",
           "model_class": "odd", "model_class_until": None, "explore_episodes": True, "explore_fmin": 0.2,
           "explore_fmax": 5.0, "sample_every": 1, "p_method": "rk4", "p_limit": 1e8, "admit_floor": 1e-3,
           "derivative": "midpoint", "smooth_window": 8, "forget_tol": 0.0, "forget_after": 20, "ridge": 3e-4,
           "explore_amplitude": 20.0, "explore_time": 1.0}
    assert S.SOLSettings.from_dict(old) == sc.get_system("double_pendulum").settings.with_(seed=0)
    with pytest.raises(sc.ParameterError, match="sample_every: removed"):
        S.SOLSettings.from_dict({**old, "sample_every": 2})
    with pytest.raises(sc.ParameterError, match="weight_metric: removed"):
        S.SOLSettings.from_dict({**old, "weight_metric": "euclid"})


def test_setting_names_cover_every_field_and_every_flat_name_maps_to_one():
    names = set(S.setting_names())
    for comp, variants in S.COMPONENTS.items():
        for cls in variants:
            assert {f"{comp}.{f.name}" for f in fields(cls)} <= names
    for flat, dotted in S.FLAT_NAMES.items():
        assert flat in names and (dotted in names or dotted in S.COMPONENTS)
    assert not set(S.FLAT_NAMES) & set(S.REMOVED_NAMES)
