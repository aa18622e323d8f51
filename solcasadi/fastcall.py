"""Low-overhead calls of casadi.Functions from the online loop.

A plain ``f(x, P, ...)`` from Python converts every argument to a DM and
allocates every result: 30–400 µs per call, more than the arithmetic at small p.
:class:`FastFunction` binds preallocated numpy arrays to the function's buffer
interface (``casadi.Function.buffer``), so a call copies the inputs in, runs the
function and leaves the outputs in place, with no allocation.  With
``native=True`` the function is first compiled to a shared library by CasADi's
code generator and the C compiler, cached on disk by the hash of its source,
and loaded with ``casadi.external``.  :func:`compile_library` compiles C sources
(the generated P-update kernels, :mod:`solcasadi.pupdate`) the same way.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile

import casadi as ca
import numpy as np

from .exceptions import SolcasadiError

__all__ = ["FastFunction", "compile_native", "compile_library", "native_available", "cache_dir", "LIBRARY_FLAGS"]

_FLAGS = ("-O2", "-fPIC", "-shared")
#: Flags of :func:`compile_library`: the generated Makefile's optimisation without FMA contraction
#: (``-march=native`` is added when the compiler takes it, and the machine's CPU then enters the
#: cache key).  Unfused, every sum of the kernels rounds in the order it is written.
LIBRARY_FLAGS = ("-std=c99", "-O3", "-ffp-contract=off", "-fPIC", "-shared")


def cache_dir() -> str:
    """Where compiled functions are kept: ``$SOLCASADI_CACHE`` or ``~/.cache/solcasadi``."""
    return os.environ.get("SOLCASADI_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "solcasadi")


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def native_available() -> bool:
    """Whether a C compiler is there to build native functions (and ``SOLCASADI_NATIVE`` is not 0)."""
    return os.environ.get("SOLCASADI_NATIVE", "1") != "0" and _compiler() is not None


def compile_native(f: ca.Function) -> ca.Function:
    """``f`` compiled to native code (cached), loaded as a ``casadi.external``.

    Raises
    ------
    SolcasadiError
        If no C compiler is found or compilation fails.
    """
    cc = _compiler()
    if cc is None:
        raise SolcasadiError("no C compiler found (set CC or install gcc) for native functions")
    name = f.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(f)
    src = cg.dump()
    key = hashlib.sha256((src + " ".join(_FLAGS) + cc).encode()).hexdigest()[:20]
    d = cache_dir()
    os.makedirs(d, exist_ok=True)
    so = os.path.join(d, f"{name}_{key}.so")
    if not os.path.exists(so):
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            c_path = os.path.join(tmp, f"{name}.c")
            with open(c_path, "w") as fh:
                fh.write(src)
            out = os.path.join(tmp, "lib.so")
            r = subprocess.run([cc, *_FLAGS, "-o", out, c_path, "-lm"], capture_output=True, text=True)
            if r.returncode != 0:
                raise SolcasadiError(f"compiling {name} failed: {r.stderr.strip()[:500]}")
            os.replace(out, so)          # atomic: parallel workers never load a half-written file
    return ca.external(name, so)


def _native_arch(cc: str) -> tuple[list, str]:
    """(``["-march=native"]``, what it expands to) when ``cc`` accepts it, else ([], "")."""
    r = subprocess.run([cc, "-march=native", "-Q", "--help=target"], capture_output=True, text=True)
    if r.returncode != 0:
        return [], ""
    return ["-march=native"], "\n".join(line for line in r.stdout.splitlines() if line.strip().startswith("-m"))


def compile_library(name: str, files: dict[str, str]) -> str:
    """The shared library of the C ``files`` ({name: text}; every ``.c`` is compiled), cached by hash.

    Returns its path.  Raises :class:`~solcasadi.exceptions.SolcasadiError` if no C compiler is
    found or compilation fails.
    """
    cc = _compiler()
    if cc is None:
        raise SolcasadiError("no C compiler found (set CC or install gcc) for native functions")
    arch, cpu = _native_arch(cc)
    flags = [*LIBRARY_FLAGS, *arch]
    text = "".join(f"//{k}\n{v}" for k, v in sorted(files.items()))
    key = hashlib.sha256((text + " ".join(flags) + cc + cpu).encode()).hexdigest()[:20]
    d = cache_dir()
    os.makedirs(d, exist_ok=True)
    so = os.path.join(d, f"{name}_{key}.so")
    if not os.path.exists(so):
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            for k, v in files.items():
                with open(os.path.join(tmp, k), "w", encoding="utf-8") as fh:
                    fh.write(v)
            srcs = [os.path.join(tmp, k) for k in sorted(files) if k.endswith(".c")]
            out = os.path.join(tmp, "lib.so")
            r = subprocess.run([cc, *flags, "-o", out, *srcs, "-lm"], capture_output=True, text=True)
            if r.returncode != 0:
                raise SolcasadiError(f"compiling {name} failed: {r.stderr.strip()[:500]}")
            os.replace(out, so)          # atomic: parallel workers never load a half-written file
    return so


def _dense(f: ca.Function) -> ca.Function:
    """f with every output densified, so each result is a plain column-major block."""
    if all(f.sparsity_out(i).is_dense() for i in range(f.n_out())) and \
            all(f.sparsity_in(i).is_dense() for i in range(f.n_in())):
        return f
    args = [ca.MX.sym(f.name_in(i), f.size_in(i)) for i in range(f.n_in())]
    outs = [ca.densify(y) for y in f.call(args)]
    return ca.Function(f.name(), args, outs, f.name_in(), f.name_out())


class FastFunction:
    """Call a casadi.Function through bound, preallocated arrays.

    Parameters
    ----------
    f : casadi.Function
        Inputs must be dense; outputs are densified.
    native : bool
        Compile to native code first (falls back to CasADi's virtual machine if
        no compiler is found).
    flat : bool
        Return column-vector outputs (scalars included) as 1-D arrays, (n,) instead
        of (n, 1), so that a caller on the hot path needs no ``ravel`` per call.

    Notes
    -----
    ``__call__`` returns the output arrays themselves: they are overwritten by
    the next call, so copy what you keep.  Every output is a (rows, cols) view of
    column-major storage (a column vector is (n, 1): ravel it), or 1-D with ``flat``.
    """

    def __init__(self, f: ca.Function, native: bool = False, flat: bool = False):
        f = _dense(f)
        self.native = False
        if native and native_available():
            f = compile_native(f)
            self.native = True
        self.function = f
        self.flat = flat
        self._setup()

    def _setup(self):
        self._buf, self._eval = self.function.buffer()
        self._in, self._in_store = self._bind(self.function, True)
        # column-vector inputs take 1-D arrays or floats directly (the common case)
        self._in = [a.reshape(-1) if v.shape[1] == 1 else v for a, v in zip(self._in_store, self._in)]
        self._one = [v.size == 1 for v in self._in]
        self.outputs, self._out_store = self._bind(self.function, False)
        if self.flat:
            self.outputs = [a.reshape(-1) if v.shape[1] == 1 else v for a, v in zip(self._out_store, self.outputs)]

    def copy(self) -> "FastFunction":
        """The same (already compiled) function with buffers of its own, for a second caller."""
        new = FastFunction.__new__(FastFunction)
        new.native, new.function, new.flat = self.native, self.function, self.flat
        new._setup()
        return new

    def _bind(self, f, inputs):
        views, store = [], []
        n = f.n_in() if inputs else f.n_out()
        for i in range(n):
            r, c = f.size_in(i) if inputs else f.size_out(i)
            a = np.zeros((c, r))                  # C-contiguous (c, r) == column-major (r, c)
            (self._buf.set_arg if inputs else self._buf.set_res)(i, memoryview(a))
            store.append(a)
            views.append(a.T)
        return views, store

    def __call__(self, *args):
        for view, one, a in zip(self._in, self._one, args):
            if one and type(a) is float:          # a float into a 1-entry input: by index, several times faster
                view[0] = a
                continue
            try:
                view[...] = a
            except ValueError:                    # e.g. a (1, 1) matrix for a length-1 vector
                view[...] = np.reshape(a, view.shape)
        self._eval()
        return self.outputs
