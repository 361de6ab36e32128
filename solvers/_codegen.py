"""C source of a batch evaluation kernel for a scalar CasADi SX function ``J(x, p)``.

The kernel evaluates ``J`` at the ``B`` rows of a strided matrix ``X``, with one parameter
vector ``p`` shared by all rows::

    int auvoa_kernel(const double *X, ptrdiff_t rs, ptrdiff_t cs, ptrdiff_t B,
                     const double *p, double *out);   /* out[b] = J(X[b*rs + i*cs], p) */

It is translated from the SX *algorithm* of the function (the instruction list CasADi's own
virtual machine runs; public API ``Function.instruction_id`` / ``instruction_input`` /
``instruction_output`` / ``instruction_constant``): every SX instruction becomes one C
statement, so the kernel computes the same expression graph, operation by operation, as
``Function.__call__`` and ``Function.generate``. Three things differ from CasADi's generator,
and they are the point (``docs/solvers.md``, "Compiled evaluation"):

* **Rows in SIMD lanes.** With ``width`` W > 1 each statement works on a GCC vector of W
  doubles, i.e. on W candidates at once (W = 2: SSE2, 4: AVX2, 8: AVX-512F). Elementary functions call
  glibc's vector math library (libmvec, ``_ZGVdN4v_sin`` ...; at most 4 ulp, like numpy's own
  SIMD loops), the rest is vector arithmetic, bit operations and selects. W = 1 is portable
  scalar C.
* **Row-invariant work hoisted.** Instructions that depend only on ``p`` and constants run
  once per call, not once per row.
* **Long graphs in segments.** A straight-line function of ~10^4 statements costs the C
  compiler's register allocator super-linear time (~30 s for M = 50 obstacles, N = 20 steps);
  past ``segment`` statements the row code is split into non-inlined functions that hand the
  values they share through a small per-lane-group array, so compile time stays ~linear.

Semantics are CasADi's scalar ones: ``fmax``/``fmin`` ignore a NaN operand (C99, as
``numpy.fmax``), ``sign(0) = 0``, ``sign(NaN) = NaN``, ``if_else_zero(c, x) = c ? x : 0`` (NaN
counts as true), comparisons give 0.0 or 1.0. An instruction without a translation raises
:class:`UnsupportedOp`; the caller then keeps the numpy cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["KERNEL_NAME", "KernelSource", "UnsupportedOp", "kernel_source", "prelude_source"]

KERNEL_NAME = "auvoa_kernel"
#: Row statements per segment function (see the module docstring).
SEGMENT = 800

#: libm functions of one / two arguments with a libmvec variant in the SSE ('b', 2 lanes),
#: AVX2 ('d', 4 lanes) and AVX-512 ('e', 8 lanes) ABIs (glibc >= 2.35).
_VEC1 = frozenset(
    [
        "sin",
        "cos",
        "tan",
        "exp",
        "log",
        "log1p",
        "expm1",
        "atan",
        "asin",
        "acos",
        "sinh",
        "cosh",
        "tanh",
        "asinh",
        "acosh",
        "atanh",
        "erf",
        "exp2",
        "log2",
        "log10",
        "cbrt",
    ]
)
_VEC2 = frozenset({"atan2", "pow", "hypot"})
#: CasADi op -> libm function.
_FN = {
    **{n.upper(): n for n in _VEC1},
    "FLOOR": "floor",
    "CEIL": "ceil",
    "ATAN2": "atan2",
    "POW": "pow",
    "CONSTPOW": "pow",
    "HYPOT": "hypot",
    "FMOD": "fmod",
    "COPYSIGN": "copysign",
}
# Scalar C ({0}, {1}: operand expressions of type double).
_SCALAR = {
    "ASSIGN": "{0}",
    "ADD": "({0} + {1})",
    "SUB": "({0} - {1})",
    "MUL": "({0} * {1})",
    "DIV": "({0} / {1})",
    "NEG": "(-{0})",
    "SQ": "({0} * {0})",
    "TWICE": "(2.0 * {0})",
    "INV": "(1.0 / {0})",
    "SQRT": "sqrt({0})",
    "FABS": "fabs({0})",
    "SIGN": "s_sign({0})",
    "FMAX": "fmax({0}, {1})",
    "FMIN": "fmin({0}, {1})",
    "LT": "(double)({0} < {1})",
    "LE": "(double)({0} <= {1})",
    "EQ": "(double)({0} == {1})",
    "NE": "(double)({0} != {1})",
    "NOT": "(double)(!{0})",
    "AND": "(double)({0} && {1})",
    "OR": "(double)({0} || {1})",
    "IF_ELSE_ZERO": "({0} ? {1} : 0.0)",
}
# Vector C ({0}, {1}: operand expressions of type vd).
_VECTOR = {
    **{k: v for k, v in _SCALAR.items() if k in {"ASSIGN", "ADD", "SUB", "MUL", "DIV", "NEG"}},
    "SQ": "({0} * {0})",
    "TWICE": "(2.0 * {0})",
    "INV": "(1.0 / {0})",
    "SQRT": "v_sqrt({0})",
    "FABS": "v_fabs({0})",
    "SIGN": "v_sign({0})",
    "FMAX": "v_fmax({0}, {1})",
    "FMIN": "v_fmin({0}, {1})",
    "LT": "v_bool({0} < {1})",
    "LE": "v_bool({0} <= {1})",
    "EQ": "v_bool({0} == {1})",
    "NE": "v_bool({0} != {1})",
    "NOT": "v_bool({0} == 0.0)",
    "AND": "v_bool(({0} != 0.0) & ({1} != 0.0))",
    "OR": "v_bool(({0} != 0.0) | ({1} != 0.0))",
    "IF_ELSE_ZERO": "v_sel({0} != 0.0, {1}, v_splat(0.0))",
}
#: libmvec ISA letter and the GCC square-root builtin, per vector width.
_ISA = {
    2: ("b", "__builtin_ia32_sqrtpd(x)"),
    4: ("d", "__builtin_ia32_sqrtpd256(x)"),
    # No plain 512-bit builtin; the lane loop becomes one vsqrtpd.
    8: ("e", "({ vd r; for (int i = 0; i < 8; ++i) r[i] = __builtin_sqrt(x[i]); r; })"),
}

_HEAD = """\
/* Generated by auvoa solvers._codegen from a CasADi SX function; do not edit. */
#include <math.h>
#include <stddef.h>
#include <string.h>
static inline double s_sign(double x) { return x < 0.0 ? -1.0 : (x > 0.0 ? 1.0 : x); }
"""
_VECTOR_HEAD = """\
typedef double vd __attribute__((vector_size({nbytes})));
typedef long long vl __attribute__((vector_size({nbytes})));
static inline vd v_splat(double c) {{ return (vd){{0}} + c; }}
static inline vd v_sel(vl m, vd a, vd b) {{ return (vd)(((vl)a & m) | ((vl)b & ~m)); }}
static inline vd v_bool(vl m) {{ return v_sel(m, v_splat(1.0), v_splat(0.0)); }}
static inline vd v_fabs(vd x) {{ return (vd)((vl)x & ((vl){{0}} + 0x7fffffffffffffffLL)); }}
static inline vd v_sign(vd x) {{
  return v_sel(x < 0.0, v_splat(-1.0), v_sel(x > 0.0, v_splat(1.0), x));
}}
/* C99 fmax/fmin: a NaN operand is ignored. */
static inline vd v_fmax(vd x, vd y) {{ return v_sel(y != y, x, v_sel(x > y, x, y)); }}
static inline vd v_fmin(vd x, vd y) {{ return v_sel(y != y, x, v_sel(x < y, x, y)); }}
static inline vd v_sqrt(vd x) {{ return {sqrt}; }}
static inline vd v_lane1(double (*f)(double), vd a) {{
  vd r; for (int i = 0; i < {w}; ++i) r[i] = f(a[i]); return r;
}}
static inline vd v_lane2(double (*f)(double, double), vd a, vd b) {{
  vd r; for (int i = 0; i < {w}; ++i) r[i] = f(a[i], b[i]); return r;
}}
"""


class UnsupportedOp(ValueError):
    """The SX function has an instruction the generator cannot translate."""


@dataclass(frozen=True)
class KernelSource:
    """A generated kernel.

    Attributes
    ----------
    code : str
        The C translation unit, ``prelude + function``.
    prelude : str
        Includes, helpers and libmvec declarations: the same text for every kernel of one
        width, so that several kernels can share one translation unit.
    function : str
        The kernel function (and its segment functions).
    width : int
        SIMD lanes (1, 2, 4 or 8).
    n_row : int
        Statements evaluated per row (per lane group when ``width > 1``).
    n_hoisted : int
        Statements evaluated once per call.
    n_segments : int
        Functions the row code is split into.
    libm : tuple of str
        Elementary functions called.
    """

    code: str
    prelude: str
    function: str
    width: int
    n_row: int
    n_hoisted: int
    n_segments: int
    libm: tuple[str, ...]


# An operand: ("x", nz) decision entry, ("p", nz) parameter entry, ("c", literal) constant,
# ("h", k) hoisted statement k, ("r", k) row statement k.
Ref = tuple[str, Any]


@dataclass(frozen=True)
class _Stmt:
    op: str
    args: tuple[Ref, ...]


def _literal(c: float) -> str:
    if math.isnan(c):
        return "NAN"
    if math.isinf(c):
        return "INFINITY" if c > 0 else "(-INFINITY)"
    # repr is the shortest string that round-trips: the compiler reads back the same double.
    return f"({float(c)!r})"


def prelude_source(width: int) -> str:
    """The text every kernel of ``width`` starts with (declares every libmvec function)."""
    if width == 1:
        return _HEAD
    letter, sqrt = _ISA[width]
    lines = [_HEAD, _VECTOR_HEAD.format(nbytes=8 * width, w=width, sqrt=sqrt)]
    for fn in sorted(_VEC1 | _VEC2):
        n_arg = 1 if fn in _VEC1 else 2
        sym = f"_ZGV{letter}N{width}{'v' * n_arg}_{fn}"
        lines.append(f"extern vd {sym}({', '.join(['vd'] * n_arg)});")
        lines.append(f"#define VF_{fn}(...) {sym}(__VA_ARGS__)")
    return "\n".join(lines) + "\n"


def _op_names() -> dict[int, str]:
    import casadi as ca

    return {getattr(ca, n): n[3:] for n in dir(ca) if n.startswith("OP_")}


def _translate(function: Any) -> tuple[list[_Stmt], list[_Stmt], Ref]:
    """SSA form of the algorithm, split into hoisted (row-invariant) and row statements."""
    names = _op_names()
    slot: dict[int, Ref] = {}
    hoisted: list[_Stmt] = []
    row: list[_Stmt] = []
    result: Ref = ("c", "(0.0)")
    for k in range(function.n_instructions()):
        code = function.instruction_id(k)
        op = names.get(code, str(code))
        ins = function.instruction_input(k)
        outs = function.instruction_output(k)
        if op == "CONST":
            slot[outs[0]] = ("c", _literal(function.instruction_constant(k)))
        elif op == "INPUT":
            slot[outs[0]] = ("x" if ins[0] == 0 else "p", int(ins[1]))
        elif op == "OUTPUT":
            result = slot[ins[0]]
        else:
            if op not in _SCALAR and op not in _FN:
                raise UnsupportedOp(f"kernel_source: no C translation for CasADi op OP_{op}")
            args = tuple(slot[i] for i in ins)
            if any(a[0] in ("x", "r") for a in args):
                slot[outs[0]] = ("r", len(row))
                row.append(_Stmt(op, args))
            else:
                slot[outs[0]] = ("h", len(hoisted))
                hoisted.append(_Stmt(op, args))
    return hoisted, row, result


def kernel_source(
    function: Any, *, width: int, segment: int = SEGMENT, name: str = KERNEL_NAME
) -> KernelSource:
    """Translate ``function`` (SX, ``(x (d, 1), p (n_p, 1)) -> J (1, 1)``) into a kernel.

    Parameters
    ----------
    function : casadi.Function
        SX function of two dense column inputs and one scalar output.
    width : {1, 2, 4, 8}
        SIMD lanes: 1 = portable scalar C; with libmvec on x86-64, 2 = SSE2, 4 = AVX2,
        8 = AVX-512F.
    segment : int
        Row statements per segment function (>= 1).
    name : str
        C name of the kernel function (a C identifier).

    Raises
    ------
    ValueError
        Bad ``width`` or ``segment``, or ``function`` without that signature.
    UnsupportedOp
        An instruction has no translation.
    """
    if width not in (1, 2, 4, 8):
        raise ValueError(f"kernel_source: width must be 1, 2, 4 or 8, got {width!r}")
    if not isinstance(segment, int) or segment < 1:
        raise ValueError(f"kernel_source: segment must be an integer >= 1, got {segment!r}")
    if not name.isidentifier() or not name.isascii():
        raise ValueError(f"kernel_source: name must be a C identifier, got {name!r}")
    if not function.is_a("SXFunction"):
        raise ValueError(f"kernel_source: function must be an SX function, got {function!r}")
    if function.n_in() != 2 or function.n_out() != 1 or function.nnz_out(0) > 1:
        raise ValueError(
            "kernel_source: function must map (x, p) to one scalar, got "
            f"{function.n_in()} inputs and {function.n_out()} outputs"
        )
    hoisted, row, result = _translate(function)
    return _Emitter(width, hoisted, row, result, segment, name).source()


#: The one-chain levels of the simulated annealing (``solvers.sa._loop_batch_single``) over
#: the kernel: level ``k``'s proposal steps are ``(r - offset) * scale_k`` (``r`` the block's
#: raw draws, ``(k, c, b)``; the first step of the solve's first level zero), its proposals
#: ``clip(cur + step, lo, hi)``, laid out as the columns of ``buf`` (d, L) (kernel strides
#: ``(1, L)``) and evaluated in one kernel call; the best of the level (the first minimum, a
#: non-finite value counting as ``+inf``) is accepted when ``f <= f_cur + thr_k``. The same
#: operations in the same order as ``solvers.sa._draw_block`` and the Python loop, so the same
#: decisions and values, bit for bit (``tests/solvers/test_compiled_eval.py``).
#: ``state`` = (f_cur, f_best, levels run, accepted, accepted uphill), read and written.
_ANNEAL = """\
int KERNEL_anneal(const double *restrict raw, const double *restrict scale, double offset,
    ptrdiff_t zero_first, const double *restrict thr, const double *restrict lo,
    const double *restrict hi, ptrdiff_t d, ptrdiff_t L, ptrdiff_t nk, ptrdiff_t props,
    const double *restrict p, double *restrict buf, double *restrict vals,
    double *restrict cur, double *restrict xbest, double *restrict state) {
  double fcur = state[0], fbest = state[1];
  ptrdiff_t nit = (ptrdiff_t)state[2], n_acc = (ptrdiff_t)state[3], n_up = (ptrdiff_t)state[4];
  const ptrdiff_t n_full = props / L;
  for (ptrdiff_t k = 0; k < nk; ++k) {
    nit += 1;
    const ptrdiff_t n = nit <= n_full ? L : props - n_full * L;
    const double *restrict rk = raw + k * d * L;
    for (ptrdiff_t c = 0; c < d; ++c) {
      const double x = cur[c], l = lo[c], h = hi[c], s = scale[k * d + c];
      for (ptrdiff_t b = 0; b < n; ++b) {
        const double step = (k == 0 && zero_first && b == 0) ? 0.0 : (rk[c * L + b] - offset) * s;
        double v = step + x;
        v = v < l ? l : v; /* np.maximum, np.minimum (no NaN, no signed zero here) */
        buf[c * L + b] = v > h ? h : v;
      }
    }
    KERNEL(buf, 1, L, n, p, vals);
    ptrdiff_t j = 0;
    double fb = INFINITY;
    for (ptrdiff_t b = 0; b < n; ++b) {
      const double v = isfinite(vals[b]) ? vals[b] : INFINITY;
      if (v < fb) { fb = v; j = b; }
    }
    if (fb <= fcur + thr[k]) {
      n_acc += 1;
      if (fb > fcur) n_up += 1;
      for (ptrdiff_t c = 0; c < d; ++c) cur[c] = buf[c * L + j];
      fcur = fb;
      if (fb < fbest) {
        fbest = fb;
        for (ptrdiff_t c = 0; c < d; ++c) xbest[c] = cur[c];
      }
    }
  }
  state[0] = fcur; state[1] = fbest;
  state[2] = (double)nit; state[3] = (double)n_acc; state[4] = (double)n_up;
  return 0;
}
"""


class _Emitter:
    """C text of a translated algorithm (see :func:`kernel_source`)."""

    def __init__(
        self,
        width: int,
        hoisted: list[_Stmt],
        row: list[_Stmt],
        result: Ref,
        segment: int,
        name: str,
    ) -> None:
        self.name = name
        self.w = width
        self.vec = width > 1
        self.hoisted = hoisted
        self.row = row
        self.result = result
        self.libm: set[str] = set()
        self.x_used = sorted({a[1] for s in row for a in s.args if a[0] == "x"} | (
            {result[1]} if result[0] == "x" else set()
        ))  # fmt: skip
        self.n_seg = max(1, -(-len(row) // segment))
        self.seg_len = segment
        # Row values used outside the segment that defines them live in the spill array.
        self.spill: dict[int, int] = {}
        if self.n_seg > 1:
            for k, s in enumerate(row):
                for a in s.args:
                    if a[0] == "r" and a[1] // segment != k // segment:
                        self.spill.setdefault(a[1], len(self.spill))
            if result[0] == "r":
                self.spill.setdefault(result[1], len(self.spill))

    # -- operands ------------------------------------------------------------------------------
    def _ref(self, a: Ref, seg: int | None) -> str:
        kind, v = a
        if kind == "c":
            return str(v)
        if kind == "p":
            return f"p[{v}]"
        if kind == "h":
            return f"h{v}" if seg is None else f"h[{v}]"
        if kind == "x":
            return f"x{v}" if seg is None or self.n_seg == 1 else f"xs[{v}]"
        if seg is not None and self.n_seg > 1 and v // self.seg_len != seg:
            return f"s[{self.spill[v]}]"
        return f"v{v}"

    def _expr(self, st: _Stmt, seg: int | None, on_row: bool) -> str:
        vec = self.vec and on_row
        args = []
        for a in st.args:
            txt = self._ref(a, seg)
            args.append(f"v_splat({txt})" if vec and a[0] in ("c", "p", "h") else txt)
        fn = _FN.get(st.op)
        if fn is not None:
            self.libm.add(fn)
            if not vec:
                return f"{fn}({', '.join(args)})"
            if fn in _VEC1 or fn in _VEC2:
                return f"VF_{fn}({', '.join(args)})"
            return f"v_lane{len(args)}({fn}, {', '.join(args)})"
        return (_VECTOR if vec else _SCALAR)[st.op].format(*args)

    # -- text ----------------------------------------------------------------------------------
    def source(self) -> KernelSource:
        t = "vd" if self.vec else "double"
        hoist = [f"  const double h{k} = {self._expr(s, None, False)};" for k, s in
                 enumerate(self.hoisted)]  # fmt: skip
        segs: list[str] = []
        if self.n_seg == 1:
            body = [f"    const {t} v{k} = {self._expr(s, None, True)};" for k, s in
                    enumerate(self.row)]  # fmt: skip
        else:
            body = self._segments(t, segs)
        kind, v = self.result
        if self.n_seg > 1 and kind == "r":
            res = f"sp.v[{self.spill[v]}]"
        elif self.n_seg > 1 and kind == "x":
            res = f"xs[{v}]"
        else:
            res = self._ref(self.result, None)
        if self.vec and self.result[0] in ("c", "p", "h"):
            res = f"v_splat({res})"
        prelude = prelude_source(self.w)
        lines = []
        if segs:
            lines.append(f"typedef struct {{ {t} v[{max(1, len(self.spill))}]; }} {self.name}_s;")
            lines += segs
        lines.append(
            f"int {self.name}(const double *restrict X, ptrdiff_t rs, ptrdiff_t cs, "
            "ptrdiff_t B, const double *restrict p, double *restrict out) {"
        )
        lines += hoist
        if self.n_seg > 1:
            n_h = max(1, len(self.hoisted))
            inits = ", ".join(f"h{k}" for k in range(len(self.hoisted))) or "0.0"
            lines.append(f"  const double hv[{n_h}] = {{{inits}}};")
            lines.append(f"  {t} xs[{max(1, max(self.x_used, default=0) + 1)}];")
            lines.append(f"  {self.name}_s sp;")
        lines += self._loop(t, body, res)
        lines += ["  return 0;", "}", ""]
        lines.append(_ANNEAL.replace("KERNEL", self.name))
        function = "\n".join(lines)
        return KernelSource(
            code=prelude + function,
            prelude=prelude,
            function=function,
            width=self.w,
            n_row=len(self.row),
            n_hoisted=len(self.hoisted),
            n_segments=self.n_seg,
            libm=tuple(sorted(self.libm)),
        )

    def _segments(self, t: str, segs: list[str]) -> list[str]:
        calls = []
        for g in range(self.n_seg):
            lo, hi = g * self.seg_len, min(len(self.row), (g + 1) * self.seg_len)
            segs.append(
                f"__attribute__((noinline)) static void {self.name}_seg{g}(const {t} *restrict xs, "
                f"{t} *restrict s, const double *restrict h, const double *restrict p) {{"
            )
            for k in range(lo, hi):
                segs.append(f"  const {t} v{k} = {self._expr(self.row[k], g, True)};")
                if k in self.spill:
                    segs.append(f"  s[{self.spill[k]}] = v{k};")
            segs.append("  (void)xs; (void)h; (void)p;")
            segs.append("}")
            calls.append(f"    {self.name}_seg{g}(xs, sp.v, hv, p);")
        return calls

    def _loop(self, t: str, body: list[str], res: str) -> list[str]:
        w = self.w
        store = "xs[{i}] = " if self.n_seg > 1 else f"const {t} x{{i}} = "
        if not self.vec:
            out = ["  for (ptrdiff_t b = 0; b < B; ++b) {"]
            out += [f"    {store.format(i=i)}X[b * rs + {i} * cs];" for i in self.x_used]
            return [*out, *body, f"    out[b] = {res};", "  }"]
        out = [f"  for (ptrdiff_t b0 = 0; b0 < B; b0 += {w}) {{", "    const ptrdiff_t i0 = b0;"]
        # Lanes past the last row repeat it: computed, never stored.
        out += [f"    const ptrdiff_t i{j} = b0 + {j} < B ? b0 + {j} : B - 1;" for j in range(1, w)]
        for i in self.x_used:
            lanes = ", ".join(f"X[i{j} * rs + {i} * cs]" for j in range(w))
            out.append(f"    {store.format(i=i)}(vd){{{lanes}}};")
        out += body
        out.append(f"    const vd r = {res};")
        out.append(f"    if (b0 + {w} <= B) memcpy(out + b0, &r, sizeof r);")
        out.append("    else for (ptrdiff_t j = 0; b0 + j < B; ++j) out[b0 + j] = r[j];")
        return [*out, "  }"]
