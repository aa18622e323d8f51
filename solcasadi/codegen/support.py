"""Which :class:`~solcasadi.controller.SOLSettings` the generated C implements."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from ..controller import SOLSettings
from ..exceptions import ParameterError
from ..settings import DERIVATIVES, SATURATIONS

__all__ = ["unsupported_settings", "check_supported", "C_DERIVATIVES", "C_SATURATIONS"]

#: SOLSettings fields the C driver implements (for derivative and saturation: these values).
C_DERIVATIVES = tuple(d for d in DERIVATIVES if d != "smoothed")
C_SATURATIONS = SATURATIONS
_C_FIELDS = {"h", "control_every", "threshold", "capacity", "min_samples", "derivative", "admit_tol",
             "admit_floor", "ridge", "p_substeps", "p_max_substeps", "p_method", "p_speed", "p_limit", "explore_amplitude", "explore_time",
             "seed", "saturation", "model_class", "model_class_until", "weight_sigma", "weight_metric", "p_warm_time",
             "p_warm_step", "explore_episodes", "explore_fmin", "explore_fmax", "sample_every",
             "decay_samples", "p_from_model", "law"}


def unsupported_settings(settings: SOLSettings) -> list[str]:
    """The settings (``name=value``) the generated C does not implement; empty if it mirrors Python.

    A field outside the implemented set counts only when it differs from its
    default (new optional levers default to the old behaviour), and fields that
    only matter together with another one (``smooth_window``, ``smooth_order`` with
    ``derivative='smoothed'``; ``forget_after``, ``forget_explore`` with
    ``forget_tol > 0``; ``model_class_until`` with ``model_class`` 'linear' or 'odd';
    ``p_warm_step`` with ``p_warm_time > 0``; ``weight_metric`` with
    ``weight_sigma > 0``) only then.  Not implemented in C: ``derivative='smoothed'``,
    forgetting (``forget_tol > 0``), ``admit_noise`` and ``law_filter``.
    """
    default = SOLSettings()
    inert = {"smooth_window": settings.derivative != "smoothed",
             "smooth_order": settings.derivative != "smoothed",
             "forget_after": settings.forget_tol == 0, "forget_explore": settings.forget_tol == 0,
             "model_class_until": settings.model_class == "full",
             "p_warm_step": getattr(settings, "p_warm_time", 0.0) == 0,
             "weight_metric": getattr(settings, "weight_sigma", 0.0) == 0}
    bad = []
    if settings.derivative not in C_DERIVATIVES:
        bad.append(f"derivative={settings.derivative!r}")
    if settings.saturation not in C_SATURATIONS:
        bad.append(f"saturation={settings.saturation!r}")
    for f in fields(settings):
        if f.name in _C_FIELDS or inert.get(f.name, False):
            continue
        v, d = getattr(settings, f.name), getattr(default, f.name)
        same = (v is d) or (type(v) is type(d) and np.array_equal(np.asarray(v, dtype=object), np.asarray(d, dtype=object)))
        if not same:
            bad.append(f"{f.name}={v!r}")
    return bad


def check_supported(settings: SOLSettings) -> None:
    bad = unsupported_settings(settings)
    if bad:
        raise ParameterError(
            "the generated C does not implement the setting(s) " + ", ".join(bad)
            + f"; it would not behave as SOLController. Supported: derivative in {C_DERIVATIVES}, saturation in "
              f"{C_SATURATIONS}, and the other fields at their defaults")

