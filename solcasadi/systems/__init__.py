"""The paper's benchmark systems, by name."""

from __future__ import annotations

from importlib import import_module

from ..exceptions import UnknownSystemError
from .base import System

__all__ = ["System", "get_system", "SYSTEMS"]

SYSTEMS = ("pendulum", "lorenz", "cartpole", "double_pendulum")


def get_system(name: str) -> System:
    """The benchmark called ``name`` (one of :data:`SYSTEMS`)."""
    if name not in SYSTEMS:
        raise UnknownSystemError(f"unknown system {name!r}; known systems: {', '.join(SYSTEMS)}")
    return import_module(f".{name}", __name__).system()
