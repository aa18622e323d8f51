"""The memory of a generated controller, measured by the C compiler rather than counted by hand.

``PREFIX_sol.h`` states no byte count: the struct's size depends on the real type,
the ABI and the compiler, and a number written next to it could drift from the
members.  :func:`state_size` compiles a two-line program against the headers and
returns what ``sizeof`` says on this machine.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile

from ..exceptions import ArgumentError, ParameterError
from .renderer import fill

__all__ = ["state_size"]


def state_size(files: dict[str, str], real: str = "double", cc: str = "cc") -> int:
    """``sizeof(PREFIX_sol_state)`` in bytes, compiled by ``cc`` for this machine.

    Parameters
    ----------
    files : dict of str to str
        The output of :func:`~solcasadi.codegen.render` (only its headers are used).
    real : {'double', 'float'}
        The real type (``-Dcasadi_real=...``, as ``make REAL=...``).
    cc : str
        A C compiler for the machine running this (the program is run).

    Returns
    -------
    int
    """
    headers = [k for k in files if k.endswith("_sol.h")]
    if len(headers) != 1:
        raise ArgumentError(f"files must hold one PREFIX_sol.h (the output of render), got {sorted(files)}")
    if real not in ("double", "float"):
        raise ParameterError(f"real must be 'double' or 'float', got {real!r}")
    if shutil.which(cc) is None:
        raise ArgumentError(f"cc={cc!r} is not a C compiler on PATH")
    prefix = headers[0][:-len("_sol.h")]
    with tempfile.TemporaryDirectory() as d:
        for name in (k for k in files if k.endswith(".h")):
            with open(os.path.join(d, name), "w", encoding="utf-8") as fh:
                fh.write(files[name])
        src, exe = os.path.join(d, "state_size.c"), os.path.join(d, "state_size")
        with open(src, "w", encoding="utf-8") as fh:
            fh.write(fill("state_size.c.in", {"P": prefix}))
        subprocess.run([cc, "-std=c99", f"-Dcasadi_real={real}", "-I", d, src, "-o", exe],
                       check=True, capture_output=True, text=True)
        out = subprocess.run([exe], check=True, capture_output=True, text=True).stdout
    return int(out)
