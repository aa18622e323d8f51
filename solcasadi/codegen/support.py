"""Which :class:`~solcasadi.SOLSettings` the generated C implements."""

from __future__ import annotations

from ..exceptions import ParameterError
from ..settings import Smoothed, SOLSettings

__all__ = ["unsupported_settings", "check_supported"]


def unsupported_settings(settings: SOLSettings) -> list[str]:
    """The settings the generated C does not implement (``name=value``); empty if it mirrors Python.

    The C implements every component but the noise tools of ``solcasadi robustness``:
    a :class:`~solcasadi.settings.Smoothed` derivative, forgetting, noise-aware
    admission and the law's state filter.
    """
    s, ident = settings, settings.identification
    bad = []
    if isinstance(s.derivative, Smoothed):
        bad.append(f"derivative={s.derivative!r}")
    if ident.forgetting is not None:
        bad.append(f"identification.forgetting={ident.forgetting!r}")
    if ident.admit_noise > 0:
        bad.append(f"identification.admit_noise={ident.admit_noise!r}")
    if s.control.state_filter > 1:
        bad.append(f"control.state_filter={s.control.state_filter!r}")
    return bad


def check_supported(settings: SOLSettings) -> None:
    """Raise :class:`~solcasadi.exceptions.ParameterError` naming the settings the C lacks."""
    bad = unsupported_settings(settings)
    if bad:
        raise ParameterError("the generated C does not implement the setting(s) " + ", ".join(bad)
                             + "; it would not behave as SOLController (the C implements every component but "
                               "a Smoothed derivative, forgetting, admit_noise and control.state_filter)")
