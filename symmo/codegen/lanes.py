r"""A group's per-step function evaluated on four steps at once: C on vectors of four doubles.

Every Newton iteration runs each group's per-step function on all of the group's steps.
CasADi's C for it is straight-line scalar code, about 19 bytes of machine code per SX
instruction (190 KB for the 10k instructions of the cylinder grasp's main step), which
the CPU fetches again for every step: the evaluation is bound by instruction fetch, not
by arithmetic. :func:`lane_source` writes the same algorithm, CasADi's own instruction
list and work slots (``Function.instruction_*``), with every work value a GCC vector of
four doubles, one lane per step, so each instruction is fetched once for four steps.

Each lane computes exactly the scalar operation: +, -, *, / and comparisons are lane-wise
IEEE operations, the transcendental functions are called lane by lane, and ``fmax``,
``fmin``, ``fabs``, ``sign`` and ``if_else_zero`` keep CasADi's meanings (C99's fmax: a
NaN argument yields the other). A function with an operation outside this set raises
:class:`UnsupportedOperation`, and its group keeps CasADi's mapped function.

The kernel ``int NAME(int n, const double *const *arg, double *const *res)`` reads input
i of step s at ``arg[i] + s * nnz_in(i)`` and writes output j at ``res[j] + s *
nnz_out(j)``: the layout of ``Function.map(n, "serial")``, so a kernel takes the place of
the mapped function on the same buffers. The last block's missing steps repeat its first
step and write to scratch. ``NAME_signature`` returns [n_in, n_out, nnz_in..., nnz_out...]
and :meth:`LaneKernel.bind` checks the buffers against it.
"""

from __future__ import annotations

import ctypes
import math
from functools import partial
from pathlib import Path

import casadi as ca
import numpy as np

from symmo.codegen.compiled import bind_buffer, library_verified
from symmo.codegen.gcc import UNIT_SEPARATOR
from symmo.errors import SymmoError

#: Steps evaluated together (doubles in a 256-bit vector).
LANES = 4
#: Statements per part function of a kernel (see :func:`lane_source`).
PART_STATEMENTS = 250
#: Part functions per translation unit: the units compile side by side on the usable CPUs.
UNIT_PARTS = 40

_OPS = {getattr(ca, name): name[3:] for name in dir(ca) if name.startswith("OP_")}
_EXPRESSION = {
    "ASSIGN": "{a}",
    "ADD": "{a} + {b}",
    "SUB": "{a} - {b}",
    "MUL": "{a} * {b}",
    "DIV": "{a} / {b}",
    "NEG": "-{a}",
    "TWICE": "{a} + {a}",
    "SQ": "{a} * {a}",
    "INV": "V(1.0) / {a}",
    "LT": "B({a} < {b})",
    "LE": "B({a} <= {b})",
    "EQ": "B({a} == {b})",
    "NE": "B({a} != {b})",
    "NOT": "B({a} == V(0.0))",
    "AND": "B(({a} != V(0.0)) & ({b} != V(0.0)))",
    "OR": "B(({a} != V(0.0)) | ({b} != V(0.0)))",
    "IF_ELSE_ZERO": "(v4)((v4i)({a} != V(0.0)) & (v4i){b})",
    "FMAX": "vfmax({a}, {b})",
    "FMIN": "vfmin({a}, {b})",
    "FABS": "vfabs({a})",
    "SIGN": "vsign({a})",
}
#: Operations computed lane by lane with the C library's function of that name.
_PER_LANE = {
    "SQRT": "sqrt", "SIN": "sin", "COS": "cos", "TAN": "tan", "ASIN": "asin", "ACOS": "acos",
    "ATAN": "atan", "EXP": "exp", "LOG": "log", "FLOOR": "floor", "CEIL": "ceil", "ERF": "erf",
    "SINH": "sinh", "COSH": "cosh", "TANH": "tanh", "ASINH": "asinh", "ACOSH": "acosh",
    "ATANH": "atanh", "LOG1P": "log1p", "EXPM1": "expm1",
}  # fmt: skip
_PER_LANE_BINARY = {
    "POW": "pow", "CONSTPOW": "pow", "ATAN2": "atan2", "FMOD": "fmod", "COPYSIGN": "copysign",
    "HYPOT": "hypot",
}  # fmt: skip

_HEADER = r"""#include <math.h>
typedef double v4 __attribute__((vector_size(32)));
typedef long long v4i __attribute__((vector_size(32)));
#define V(c) ((v4){(c), (c), (c), (c)})
#define B(m) ((v4)((v4i)(m) & (v4i)V(1.0)))
#define L1(f, a) ((v4){f((a)[0]), f((a)[1]), f((a)[2]), f((a)[3])})
#define L2(f, a, b) ((v4){f((a)[0], (b)[0]), f((a)[1], (b)[1]), f((a)[2], (b)[2]), f((a)[3], (b)[3])})
static inline v4 vsel(v4i m, v4 a, v4 b) { return (v4)((m & (v4i)a) | (~m & (v4i)b)); }
static inline v4 vfmax(v4 a, v4 b) { return vsel((a > b) | (b != b), a, b); }
static inline v4 vfmin(v4 a, v4 b) { return vsel((a < b) | (b != b), a, b); }
static inline v4 vfabs(v4 a) { return (v4)((v4i)a & ~(v4i)V(-0.0)); }
static inline v4 vsign(v4 a) { return vsel(a < V(0.0), V(-1.0), vsel(a > V(0.0), V(1.0), a)); }
"""


class UnsupportedOperation(SymmoError):
    """The function holds an operation the lane code does not write (CasADi's map serves it)."""


def _constant(c: float) -> str:
    if math.isnan(c):
        return "NAN"
    if math.isinf(c):
        return "INFINITY" if c > 0 else "-INFINITY"
    return repr(float(c))


def _instructions(fn: ca.Function) -> list[str]:
    """One C statement per SX instruction of ``fn`` (outputs: one store per lane)."""
    body = []
    for k in range(fn.n_instructions()):
        op = _OPS.get(fn.instruction_id(k), str(fn.instruction_id(k)))
        i, o = fn.instruction_input(k), fn.instruction_output(k)
        if op == "INPUT":
            lanes = ", ".join(f"x[{i[0]}][{lane}][{i[1]}]" for lane in range(LANES))
            body.append(f"w[{o[0]}] = (v4){{{lanes}}};")
        elif op == "OUTPUT":
            body += [f"y[{o[0]}][{lane}][{o[1]}] = w[{i[0]}][{lane}];" for lane in range(LANES)]
        elif op == "CONST":
            body.append(f"w[{o[0]}] = V({_constant(fn.instruction_constant(k))});")
        else:
            a = f"w[{i[0]}]"
            b = f"w[{i[1]}]" if len(i) > 1 else ""
            if op in _EXPRESSION:
                expr = _EXPRESSION[op].format(a=a, b=b)
            elif op in _PER_LANE:
                expr = f"L1({_PER_LANE[op]}, {a})"
            elif op in _PER_LANE_BINARY:
                expr = f"L2({_PER_LANE_BINARY[op]}, {a}, {b})"
            else:
                raise UnsupportedOperation(f"{fn.name()}: operation {op} has no lane code")
            body.append(f"w[{o[0]}] = {expr};")
    return body


def lane_source(fn: ca.Function, name: str) -> str:
    """C source of the kernel ``name`` evaluating the SX function ``fn`` on n steps (module doc).

    The statements are cut into parts of :data:`PART_STATEMENTS`, each a function of the
    work array: gcc's register allocation grows faster than linearly with a function's
    size, so the parts compile in less than half the time of one function, and run within
    a few per cent of it (the work values live in the L1 cache either way). The parts go
    into translation units of :data:`UNIT_PARTS` (cut by
    :data:`~symmo.codegen.gcc.UNIT_SEPARATOR`), which gcc compiles in parallel;
    the first unit holds the kernel itself.

    Raises:
        UnsupportedOperation: when ``fn`` is not an SX function or holds an operation
            outside the supported set.
    """
    if not fn.is_a("SXFunction"):
        raise UnsupportedOperation(f"{fn.name()} is a {fn.class_name()}, not an SX function")
    body = _instructions(fn)
    n_in, n_out = fn.n_in(), fn.n_out()
    nnz_in = [fn.nnz_in(j) for j in range(n_in)]
    nnz_out = [fn.nnz_out(j) for j in range(n_out)]
    signature = [n_in, n_out, *nnz_in, *nnz_out]
    parts = [body[k : k + PART_STATEMENTS] for k in range(0, len(body), PART_STATEMENTS)]
    part = (
        '__attribute__((visibility("hidden"))) '
        "void {name}_{c}(v4* restrict w, const double* (*x)[4], double* (*y)[4])"
    )
    lines = [
        _HEADER,
        f"static const int {name}_sig[] = {{{', '.join(map(str, signature))}}};",
        f"const int* {name}_signature(void) {{ return {name}_sig; }}",
    ]
    lines += [part.format(name=name, c=c) + ";" for c in range(len(parts))]
    lines += [
        f"int {name}(int n, const double* const* arg, double* const* res) {{",
        f"  double scratch[{max([1, *nnz_out])}];",
        f"  v4 w[{max(1, fn.sz_w())}];",
        f"  const double* x[{max(1, n_in)}][4];",
        f"  double* y[{max(1, n_out)}][4];",
        "  for (int base = 0; base < n; base += 4) {",
        "    for (int lane = 0; lane < 4; ++lane) {",
        "      int ok = base + lane < n;",
        "      long s = ok ? base + lane : base;",
    ]
    lines += [f"      x[{j}][lane] = arg[{j}] + s * {size};" for j, size in enumerate(nnz_in)]
    lines += [f"      y[{j}][lane] = ok ? res[{j}] + s * {size} : scratch;" for j, size in enumerate(nnz_out)]
    lines.append("    }")
    lines += [f"    {name}_{c}(w, x, y);" for c in range(len(parts))]
    lines += ["  }", "  return 0;", "}"]
    for first in range(0, len(parts), UNIT_PARTS):
        lines += [UNIT_SEPARATOR, _HEADER]
        for c in range(first, min(first + UNIT_PARTS, len(parts))):
            lines.append(part.format(name=name, c=c) + " {")
            lines += ["  " + statement for statement in parts[c]]
            lines.append("}")
    lines.append("")
    return "\n".join(lines)


class LaneKernel:
    """A compiled lane kernel over ``steps`` steps, loaded from its shared library.

    Args:
        name: the kernel's C name.
        path: the library.
        steps: the number of steps it is called on.
    """

    def __init__(self, name: str, path: Path, steps: int):
        self.name, self.path, self.steps = name, Path(path), int(steps)
        self._lib = ctypes.CDLL(str(path))
        sig = getattr(self._lib, f"{name}_signature")
        sig.restype = ctypes.POINTER(ctypes.c_int)
        head = sig()
        n_in, n_out = head[0], head[1]
        self.nnz_in = [head[2 + j] for j in range(n_in)]
        self.nnz_out = [head[2 + n_in + j] for j in range(n_out)]
        self._fn = getattr(self._lib, name)
        self._fn.restype = ctypes.c_int
        self._fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]

    def bind(self, args, results):
        """Bind one contiguous float array per input and output; returns (keep-alive, evaluate).

        ``evaluate()`` runs the kernel on all ``steps`` steps (the ctypes call itself, no
        Python frame between: it is on AL-Newton's hot path).

        Raises:
            ValueError: when the arrays do not match the kernel's inputs and outputs.
        """
        keep = self._pointers(args, results)
        return keep, partial(self._fn, self.steps, keep[0], keep[1])

    def bind_first(self, args, results):
        """As :meth:`bind`, but ``evaluate(n)`` runs the kernel on the first n <= ``steps`` steps."""
        keep = self._pointers(args, results)
        fn, arg, res, limit = self._fn, keep[0], keep[1], self.steps

        def evaluate(n: int) -> int:
            if not 0 <= n <= limit:
                raise ValueError(f"{self.name}: {n} steps asked of buffers for {limit}")
            return fn(n, arg, res)

        return keep, evaluate

    def _pointers(self, args, results):
        # (pointer array of the inputs, of the outputs, the arrays), checked against the signature
        arrays = [*args, *results]
        sizes = [n * self.steps for n in (*self.nnz_in, *self.nnz_out)]
        if len(args) != len(self.nnz_in) or len(results) != len(self.nnz_out):
            raise ValueError(f"{self.name}: {len(args)} inputs, {len(results)} outputs for {sizes}")
        for a, size in zip(arrays, sizes, strict=True):
            if a.dtype != np.float64 or not a.flags.c_contiguous or a.size != size:
                raise ValueError(f"{self.name}: buffers must be contiguous float64 arrays of sizes {sizes}")
        pointers = [a.ctypes.data if a.size else None for a in arrays]
        arg = (ctypes.c_void_p * len(args))(*pointers[: len(args)])
        res = (ctypes.c_void_p * len(results))(*pointers[len(args) :])
        return arg, res, arrays


def load_kernel(name: str, path: Path, steps: int) -> LaneKernel | None:
    """The kernel from a library whose bytes match its sidecar, or None."""
    if not library_verified(path):
        return None
    try:
        return LaneKernel(name, path, steps)
    except (OSError, AttributeError, ValueError):
        return None


def bind_mapped(fn, args, results):
    """Bind buffers to a :class:`LaneKernel` or a CasADi mapped function: (keep-alive, evaluate)."""
    if isinstance(fn, LaneKernel):
        return fn.bind(args, results)
    return bind_buffer(fn, args, results)
