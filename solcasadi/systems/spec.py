"""A system named the way the command line names it: a benchmark, or ``FILE.py:NAME``.

A user's plant does not have to live in the package.  A Python file that
defines a :class:`~solcasadi.System`, or a zero-argument callable returning
one, is enough::

    # my_plant.py
    from solcasadi import System
    def plant():
        return System(name="my_plant", n=2, m=1, dynamics=..., make_bases=..., ...)

    $ solcasadi run my_plant.py:plant

:func:`load_system` resolves every form the experiment functions accept: a
:class:`System` passes through, a registered name is built by
:func:`~solcasadi.systems.get_system`, and ``FILE.py:NAME`` is imported from the
path (the file's folder is on ``sys.path`` while it is imported, so it may
import its neighbours).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys

from ..exceptions import ArgumentError, SystemFileError, UnknownSystemError
from .base import System

__all__ = ["load_system", "system_from_file", "is_file_spec", "split_file_spec"]


def is_file_spec(spec) -> bool:
    """Whether ``spec`` is a string of the form ``FILE.py:NAME``."""
    return isinstance(spec, str) and ":" in spec and spec.rpartition(":")[0].endswith(".py")


def split_file_spec(spec: str) -> tuple[str, str]:
    """``"path/to/file.py:NAME"`` → ``("path/to/file.py", "NAME")``.

    Raises
    ------
    UnknownSystemError
        If ``spec`` is not of that form or NAME is not a Python identifier.
    """
    path, _, name = spec.rpartition(":")
    if not path.endswith(".py") or not name.isidentifier():
        raise UnknownSystemError(f"system {spec!r} is not of the form FILE.py:NAME "
                                 "(NAME: a System or a function returning one)")
    return path, name


def _import_file(path: str):
    """Import the file at ``path`` as a module of its own (registered in ``sys.modules``)."""
    full = os.path.abspath(path)
    if not os.path.isfile(full):
        raise SystemFileError(f"system file {path!r} not found")
    stem = os.path.splitext(os.path.basename(full))[0]
    # unique per path, so two files called plant.py do not replace each other
    modname = f"_solcasadi_user_{stem}_{hashlib.sha1(full.encode()).hexdigest()[:10]}"
    spec = importlib.util.spec_from_file_location(modname, full)
    if spec is None or spec.loader is None:
        raise SystemFileError(f"system file {path!r} cannot be imported as Python")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module          # dataclasses and pickling look the module up here
    folder = os.path.dirname(full)
    sys.path.insert(0, folder)
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        del sys.modules[modname]
        raise SystemFileError(f"importing system file {path!r} raised {type(e).__name__}: {e}") from e
    finally:
        try:
            sys.path.remove(folder)
        except ValueError:
            pass
    return module


def system_from_file(path: str, name: str) -> System:
    """The :class:`System` called ``name`` in the Python file ``path``.

    ``name`` is a :class:`System`, or a callable taking no arguments that
    returns one (called once per load).

    Raises
    ------
    SystemFileError
        The file is missing, importing it raises, it has no ``name``, or calling
        ``name`` raises; the message names the file and ``name``.
    ArgumentError
        ``name`` is neither a System nor a callable, or the callable returns
        something else.
    """
    module = _import_file(path)
    where = f"{path}:{name}"
    if not hasattr(module, name):
        public = sorted(k for k, v in vars(module).items() if not k.startswith("_")
                        and (isinstance(v, System) or (callable(v) and getattr(v, "__module__", None)
                                                       == module.__name__)))
        hint = f"; it defines {', '.join(public)}" if public else ""
        raise SystemFileError(f"system file {path!r} has no {name!r}{hint}")
    obj = getattr(module, name)
    if isinstance(obj, System):
        return obj
    if not callable(obj):
        raise ArgumentError(f"{where} must be a solcasadi.System or a function returning one, "
                            f"got {type(obj).__name__}")
    try:
        made = obj()
    except Exception as e:
        raise SystemFileError(f"{where}() raised {type(e).__name__}: {e}") from e
    if not isinstance(made, System):
        raise ArgumentError(f"{where}() must return a solcasadi.System, got {type(made).__name__}")
    return made


def load_system(spec) -> System:
    """A :class:`System` from a System, a benchmark name or ``FILE.py:NAME``.

    Raises
    ------
    UnknownSystemError
        An unknown benchmark name.
    SystemFileError, ArgumentError
        See :func:`system_from_file`; ArgumentError also for a ``spec`` of
        another type.
    """
    if isinstance(spec, System):
        return spec
    if not isinstance(spec, str):
        raise ArgumentError(f"system must be a System, a benchmark name or 'FILE.py:NAME', "
                            f"got {type(spec).__name__}")
    if is_file_spec(spec):
        return system_from_file(*split_file_spec(spec))
    from . import get_system
    return get_system(spec)
