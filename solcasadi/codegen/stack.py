"""Worst-case stack of a C function from GCC's call-graph files (``-fcallgraph-info=su``).

GCC writes one ``.ci`` file per translation unit (VCG text): a node per function with its
frame size from ``-fstack-usage`` ("N bytes (static)"), and an edge per call.  The worst
case of a root is the largest sum of frames along any call chain from it.  Functions with
no frame in the files (libm, memcpy, newlib) count as 0 and are listed, so the bound
holds for the compiled code only; a call cycle or a frame that is not ``static``
(variable-length arrays, alloca) makes a bound impossible and raises.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..exceptions import ArgumentError, ParameterError

__all__ = ["StackBound", "read_callgraph", "read_disassembly", "worst_stack", "worst_stack_elf"]

_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
_FRAME = re.compile(r"\\n(\d+) bytes \(([a-z,]+)\)")


@dataclass
class StackBound:
    """The worst-case stack of ``root``: ``bytes`` along ``path`` (outermost first).

    ``unknown`` lists the functions called on some chain whose frames the call-graph
    files do not have (library code), counted as 0 bytes.
    """

    root: str
    bytes: int
    path: list[str]
    unknown: list[str] = field(default_factory=list)


def read_callgraph(texts):
    """Frames and calls from the text of ``.ci`` files: ({function: (bytes, kind)}, {function: callees}).

    A static function is named ``file.c:name`` as GCC names it, others by their name.
    """
    frames, calls = {}, {}
    for text in texts:
        for title, label in _NODE.findall(text):
            m = _FRAME.search(label)
            if m:
                frames[title] = (int(m.group(1)), m.group(2))
        for src, dst in _EDGE.findall(text):
            calls.setdefault(src, set()).add(dst)
    return frames, calls


def worst_stack(texts, root: str) -> StackBound:
    """The worst-case stack of function ``root`` over the call-graph files' texts ``texts``.

    Raises
    ------
    ArgumentError
        If ``root`` has no frame in the files.
    ParameterError
        If a chain from ``root`` has a call cycle or a frame that is not static.
    """
    return _worst(*read_callgraph(texts), root)


def _worst(frames, calls, root):
    if root not in frames:
        raise ArgumentError(f"root {root!r} has no frame in the call-graph files")
    memo, unknown = {}, set()

    def walk(f, stack):
        if f in memo:
            return memo[f]
        if f in stack:
            raise ParameterError(f"call cycle through {f!r}: the stack has no static bound")
        if f not in frames:
            unknown.add(f)
            return 0, [f]
        size, kind = frames[f]
        if kind != "static":
            raise ParameterError(f"function {f!r} has a {kind} frame: the stack has no static bound")
        best, best_path = 0, []
        for g in sorted(calls.get(f, ())):
            b, p = walk(g, stack | {f})
            if b > best or not best_path:
                best, best_path = b, p
        memo[f] = (size + best, [f] + best_path)
        return memo[f]

    total, path = walk(root, frozenset())
    return StackBound(root, total, path, sorted(unknown))


# --- the linked program: frames and calls read off the disassembly (library code included) ----
_FUNC = re.compile(r"^[0-9a-f]+ <([^>]+)>:$")
_INSN = re.compile(r"^\s+[0-9a-f]+:\s+(\S+)\s*(.*)$")
_TARGET = re.compile(r"<([^>+]+)>")
_REGS = re.compile(r"\{([^}]*)\}")


def _reg_count(regs: str) -> int:
    """Registers in an ARM register list such as ``r4, r5, lr`` or ``d8-d15``."""
    n = 0
    for part in regs.split(","):
        part = part.strip()
        if "-" in part:
            a, b = (int(re.sub(r"\D", "", x)) for x in part.split("-"))
            n += b - a + 1
        elif part:
            n += 1
    return n


def read_disassembly(text: str):
    """Frames and calls of every function in ``arm-none-eabi-objdump -d`` output of a Thumb-2 program.

    A function's frame is the sum of all it pushes (push, stmdb sp!, vpush, str ..., [sp, #-n]!)
    and of every ``sub sp`` by a constant: an upper bound when a function pushes on several
    paths.  Calls are ``bl``/``blx`` to a symbol and ``b`` to another function (a tail call).
    Returns ({function: (bytes, kind)}, {function: callees}); kind is ``static``, or ``dynamic``
    for ``sub sp, rN`` or an indirect call (``blx rN``), whose callee is unknown.
    """
    frames, calls = {}, {}
    cur = None
    for line in text.splitlines():
        m = _FUNC.match(line)
        if m:
            cur = m.group(1)
            frames[cur] = [0, "static"]
            calls[cur] = set()
            continue
        m = _INSN.match(line)
        if cur is None or not m:
            continue
        op, args = m.group(1), re.split(r"[;@]", m.group(2))[0].strip()
        base = op.split(".")[0]
        regs = _REGS.search(args)
        if base == "push" and regs:
            frames[cur][0] += 4 * _reg_count(regs.group(1))
        elif base == "stmdb" and args.startswith("sp!") and regs:
            frames[cur][0] += 4 * _reg_count(regs.group(1))
        elif base in ("vpush", "vstmdb") and (base == "vpush" or args.startswith("sp!")) and regs:
            r = regs.group(1)
            frames[cur][0] += (8 if "d" in r else 4) * _reg_count(r)
        elif base in ("str", "strd") and re.search(r"\[sp, #-(\d+)\]!", args):
            frames[cur][0] += int(re.search(r"\[sp, #-(\d+)\]!", args).group(1))
        elif base in ("sub", "subw") and re.match(r"sp, (sp, )?#\d+", args):
            frames[cur][0] += int(args.rsplit("#", 1)[1])
        elif base in ("sub", "subw") and re.match(r"sp, (sp, )?r\d+", args):
            frames[cur][1] = "dynamic"
        elif base in ("bl", "blx"):
            t = _TARGET.search(args)
            if t:
                calls[cur].add(t.group(1))
            elif re.match(r"r\d+|ip|lr", args):
                frames[cur][1] = "dynamic"
        elif base == "b" or (op.startswith("b") and op[1:3] in ("eq", "ne", "cs", "cc", "mi", "pl", "vs", "vc",
                                                                "hi", "ls", "ge", "lt", "gt", "le")):
            t = _TARGET.search(args)
            if t and t.group(1) != cur:
                calls[cur].add(t.group(1))
    return {f: (v[0], v[1]) for f, v in frames.items()}, calls


def worst_stack_elf(disassembly: str, root: str) -> StackBound:
    """The worst-case stack of ``root`` in a linked program (``arm-none-eabi-objdump -d`` text):
    the generated code, newlib's libm and the compiler's run-time library alike.

    Raises as :func:`worst_stack` (an indirect call on a chain from ``root`` counts as not static).
    """
    return _worst(*read_disassembly(disassembly), root)


def main(argv=None) -> int:
    """``python -m solcasadi.codegen.stack PROGRAM.elf FUNCTION [OBJDUMP]``: print the worst-case stack."""
    import subprocess
    import sys
    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (2, 3):
        print(main.__doc__, file=sys.stderr)
        return 2
    objdump = args[2] if len(args) == 3 else "arm-none-eabi-objdump"
    text = subprocess.run([objdump, "-d", "--no-show-raw-insn", args[0]], capture_output=True, text=True,
                          check=True).stdout
    b = worst_stack_elf(text, args[1])
    print(f"{b.root}: {b.bytes} bytes worst case, along {' > '.join(b.path)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
