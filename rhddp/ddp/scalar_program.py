"""A problem's step as straight-line scalar code, for the solver's compiled loops
(:mod:`rhddp.ddp.step_kernels`, docs/design.md §4).

The step of a :class:`~rhddp.ddp.problem.Problem` acts row-wise on its leading dimensions, so
one row of it, ``x (n,), u (m,) -> F(x, u) (n,)``, is a fixed sequence of scalar operations.
:func:`scalar_program` records that sequence once (``make_fx`` on a single row gives the ATen
graph) and writes it out as Python statements on scalars, one statement per element and
operation, optionally with forward-mode derivatives with respect to ``z = [x, u]`` (each
scalar carries its ``n+m`` partials, zeros dropped). The statements are meant to be pasted
into a numba loop over rows and time steps, where they run without eager torch's per-operation
overhead.

Only a subset of ATen is understood: element-wise arithmetic and the usual functions, indexing
and reshaping, stacking, sums and small matrix products, comparisons with ``where``/``clamp``,
constants. Anything else raises :class:`UnsupportedStepError`, and the solver keeps its torch
code.
The recording is at one point, so Python control flow on tensor values is frozen there;
:mod:`rhddp.ddp.step_kernels` checks the compiled step against ``problem.step`` before using
it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


class UnsupportedStepError(Exception):
    """The step uses an operation (or a shape) the scalar program cannot express."""


@dataclass
class ScalarProgram:
    """Statements computing one row of the step.

    Inputs are the names ``x0..x{n-1}``, ``u0..u{m-1}``; ``lines`` assign the outputs ``F``
    (n names or literals) and, with derivatives, ``dF`` (n lists of n+m names or literals,
    ``dF[i][j] = dF_i / dz_j``). ``ops``: scalar operations recorded (a cost measure).
    """

    lines: list[str]
    F: list[str]
    dF: list[list[str]] | None
    ops: int


class _S:
    """A scalar of the program: an expression ``v`` (a name or a literal), its value if
    constant, and its partials ``d`` (a list of names/literals with None for zero, or None
    when all are zero)."""

    __slots__ = ("v", "c", "d")

    def __init__(self, v: str, c: float | None = None, d: list | None = None) -> None:
        self.v, self.c, self.d = v, c, d


def _lit(c: float) -> _S:
    c = float(c)
    if math.isnan(c):
        return _S("np.nan", c)
    if math.isinf(c):
        return _S("np.inf" if c > 0 else "(-np.inf)", c)
    return _S(f"({c!r})", c)


class _Writer:
    def __init__(self, nz: int, derivatives: bool) -> None:
        self.lines: list[str] = []
        self.nz, self.derivatives, self.count = nz, derivatives, 0

    def new(self, expr: str) -> str:
        name = f"v{self.count}"
        self.count += 1
        self.lines.append(f"{name} = {expr}")
        return name

    def lin(self, terms: list[tuple[str | None, list | None]]) -> list | None:
        """Partials of sum_t coef_t * d_t (coef None means 1), zeros dropped."""
        if not self.derivatives:
            return None
        out: list = [None] * self.nz
        for k in range(self.nz):
            parts, bare = [], None
            for coef, d in terms:
                if d is None or d[k] is None:
                    continue
                parts.append(d[k] if coef is None else f"{coef} * {d[k]}")
                bare = d[k] if coef is None else None
            if len(parts) == 1 and bare is not None:
                out[k] = bare  # the same partial, no statement needed
            elif parts:
                out[k] = self.new(" + ".join(parts))
        return out if any(p is not None for p in out) else None

    # element-wise operations on scalars -------------------------------------------------------
    def binary(self, op: str, a: _S, b: _S) -> _S:
        if a.c is not None and b.c is not None:
            return _lit(_FOLD[op](a.c, b.c))
        if op == "add":
            return _S(self.new(f"{a.v} + {b.v}"), d=self.lin([(None, a.d), (None, b.d)]))
        if op == "sub":
            return _S(self.new(f"{a.v} - {b.v}"), d=self.lin([(None, a.d), ("(-1.0)", b.d)]))
        if op == "mul":
            return _S(self.new(f"{a.v} * {b.v}"), d=self.lin([(b.v, a.d), (a.v, b.d)]))
        if op == "div":
            v = self.new(f"{a.v} / {b.v}")
            if not self.derivatives or (a.d is None and b.d is None):
                return _S(v)
            inv = self.new(f"1.0 / {b.v}")
            neg = self.new(f"-{v} * {inv}") if b.d is not None else None
            return _S(v, d=self.lin([(inv, a.d), (neg, b.d)]))
        if op == "atan2":  # atan2(a, b): d = (b da - a db) / (a^2 + b^2)
            v = self.new(f"math.atan2({a.v}, {b.v})")
            if not self.derivatives or (a.d is None and b.d is None):
                return _S(v)
            r = self.new(f"1.0 / ({a.v} * {a.v} + {b.v} * {b.v})")
            return _S(v, d=self.lin([(self.new(f"{b.v} * {r}"), a.d),
                                     (self.new(f"-{a.v} * {r}"), b.d)]))
        if op in ("maximum", "minimum"):
            cmp = ">=" if op == "maximum" else "<="
            v = self.new(f"{a.v} if {a.v} {cmp} {b.v} else {b.v}")
            return _S(v, d=self._pick(f"{a.v} {cmp} {b.v}", a, b))
        if op in _CMP:
            return _S(self.new(f"{a.v} {_CMP[op]} {b.v}"))
        raise UnsupportedStepError(op)

    def _pick(self, cond: str, a: _S, b: _S) -> list | None:
        if not self.derivatives or (a.d is None and b.d is None):
            return None
        out = []
        for k in range(self.nz):
            da = "0.0" if a.d is None or a.d[k] is None else a.d[k]
            db = "0.0" if b.d is None or b.d[k] is None else b.d[k]
            out.append(None if da == db == "0.0" else self.new(f"{da} if {cond} else {db}"))
        return out

    def where(self, c: _S, a: _S, b: _S) -> _S:
        if c.c is not None:
            return a if c.c else b
        return _S(self.new(f"{a.v} if {c.v} else {b.v}"), d=self._pick(c.v, a, b))

    def unary(self, op: str, a: _S, arg: float | None = None) -> _S:
        if op == "pow":
            return self.power(a, arg)
        if a.c is not None:
            return _lit(_UNARY_FOLD[op](a.c))
        expr, dexpr = _UNARY[op]
        v = self.new(expr.format(a=a.v))
        if not self.derivatives or a.d is None:
            return _S(v)
        coef = self.new(dexpr.format(a=a.v, v=v))
        return _S(v, d=self.lin([(coef, a.d)]))

    def power(self, a: _S, e: float) -> _S:
        if a.c is not None:
            return _lit(a.c ** e)
        e = float(e)
        if e == 2.0:
            v, coef = f"{a.v} * {a.v}", f"2.0 * {a.v}"
        elif e == 3.0:
            v, coef = f"{a.v} * {a.v} * {a.v}", f"3.0 * {a.v} * {a.v}"
        elif e == 1.0:
            return a
        elif e == 0.5:
            v, coef = f"math.sqrt({a.v})", f"0.5 / math.sqrt({a.v})"
        elif e == -1.0:
            v, coef = f"1.0 / {a.v}", f"-1.0 / ({a.v} * {a.v})"
        elif e == -2.0:
            v, coef = f"1.0 / ({a.v} * {a.v})", f"-2.0 / ({a.v} * {a.v} * {a.v})"
        else:
            v, coef = f"{a.v} ** {e!r}", f"{e!r} * {a.v} ** {e - 1.0!r}"
        name = self.new(v)
        if not self.derivatives or a.d is None:
            return _S(name)
        return _S(name, d=self.lin([(self.new(coef), a.d)]))


_FOLD = {
    "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b if b != 0 else math.copysign(math.inf, a) * math.copysign(1, b),
    "atan2": math.atan2, "maximum": max, "minimum": min,
    "gt": lambda a, b: float(a > b), "lt": lambda a, b: float(a < b),
    "ge": lambda a, b: float(a >= b), "le": lambda a, b: float(a <= b),
    "eq": lambda a, b: float(a == b), "ne": lambda a, b: float(a != b),
}
_CMP = {"gt": ">", "lt": "<", "ge": ">=", "le": "<=", "eq": "==", "ne": "!="}
# name: (value, partial coefficient given the argument a and the value v)
_UNARY = {
    "sin": ("math.sin({a})", "math.cos({a})"),
    "cos": ("math.cos({a})", "-math.sin({a})"),
    "tan": ("math.tan({a})", "1.0 + {v} * {v}"),
    "tanh": ("math.tanh({a})", "1.0 - {v} * {v}"),
    "exp": ("math.exp({a})", "{v}"),
    "log": ("math.log({a})", "1.0 / {a}"),
    "sqrt": ("math.sqrt({a})", "0.5 / {v}"),
    "rsqrt": ("1.0 / math.sqrt({a})", "-0.5 * {v} / {a}"),
    "neg": ("-{a}", "(-1.0)"),
    "abs": ("abs({a})", "(1.0 if {a} > 0 else (-1.0 if {a} < 0 else 0.0))"),
    "reciprocal": ("1.0 / {a}", "-{v} * {v}"),
    "sigmoid": ("1.0 / (1.0 + math.exp(-{a}))", "{v} * (1.0 - {v})"),
    "atan": ("math.atan({a})", "1.0 / (1.0 + {a} * {a})"),
    "asin": ("math.asin({a})", "1.0 / math.sqrt(1.0 - {a} * {a})"),
    "acos": ("math.acos({a})", "-1.0 / math.sqrt(1.0 - {a} * {a})"),
    "sinh": ("math.sinh({a})", "math.cosh({a})"),
    "cosh": ("math.cosh({a})", "math.sinh({a})"),
}
_UNARY_FOLD = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "tanh": math.tanh, "exp": math.exp,
    "log": math.log, "sqrt": math.sqrt, "rsqrt": lambda a: 1.0 / math.sqrt(a),
    "neg": lambda a: -a, "abs": abs, "reciprocal": lambda a: 1.0 / a,
    "sigmoid": lambda a: 1.0 / (1.0 + math.exp(-a)), "atan": math.atan, "asin": math.asin,
    "acos": math.acos, "sinh": math.sinh, "cosh": math.cosh,
}
_BINARY_OPS = {"add", "sub", "mul", "div", "atan2", "maximum", "minimum", *_CMP}
_IDENTITY = {"clone", "alias", "detach", "lift_fresh_copy", "contiguous", "_to_copy",
             "view_as", "positive"}


def _arr(w: _Writer, value) -> np.ndarray:
    """A node's value as an object array of scalars (constants and Python numbers too)."""
    if isinstance(value, np.ndarray):
        return value
    if isinstance(value, (bool, int, float)):
        return np.array(_lit(value), dtype=object)
    raise UnsupportedStepError(f"argument {value!r}")


def _elementwise(fn, *arrays: np.ndarray) -> np.ndarray:
    arrays = np.broadcast_arrays(*arrays)
    out = np.empty(arrays[0].shape, dtype=object)
    for idx in np.ndindex(out.shape):
        out[idx] = fn(*(a[idx] for a in arrays))
    return out


def _sum(w: _Writer, a: np.ndarray, dims, keepdim: bool) -> np.ndarray:
    dims = tuple(range(a.ndim)) if not dims else tuple(d % a.ndim for d in dims)
    moved = np.moveaxis(a, dims, tuple(range(-len(dims), 0)))
    flat = moved.reshape(*moved.shape[:moved.ndim - len(dims)], -1)
    out = np.empty(flat.shape[:-1], dtype=object)
    for idx in np.ndindex(out.shape):
        acc = flat[idx][0]
        for s in flat[idx][1:]:
            acc = w.binary("add", acc, s)
        out[idx] = acc if flat.shape[-1] else _lit(0.0)
    if keepdim:
        for d in sorted(dims):
            out = np.expand_dims(out, d)
    return out


def _matmul(w: _Writer, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., p, q) @ (..., q, r) with broadcast batch dims."""
    if a.ndim < 2 or b.ndim < 2:
        raise UnsupportedStepError("matmul of vectors")
    prod = _elementwise(lambda x, y: w.binary("mul", x, y), a[..., :, :, None], b[..., None, :, :])
    return _sum(w, prod, [-2], False)


def _constant(t: Tensor) -> np.ndarray:
    if t.is_complex():
        raise UnsupportedStepError("complex constant")
    vals = t.detach().to(torch.float64).cpu().numpy()
    out = np.empty(vals.shape, dtype=object)
    for idx in np.ndindex(vals.shape):
        out[idx] = _lit(vals[idx])
    return out


def scalar_program(step, n: int, m: int, x: Tensor, u: Tensor, *,
                   derivatives: bool = False) -> ScalarProgram:
    """Record ``step`` on one row and write it as scalar statements.

    step: the problem's ``step`` (or ``reward``: a function of the row with one value per
    row, then ``F`` has one entry); x: (n,), u: (m,) the point it is recorded at (Python
    control flow on values follows that point). ``derivatives``: also the partials
    ``dF_i/dz_j``. Raises :class:`UnsupportedStepError` for an operation outside the
    supported set or an output of another shape (e.g. a per-problem parameter broadcast
    against the row).
    """
    from torch.fx.experimental.proxy_tensor import make_fx

    x1, u1 = x.detach().reshape(1, n), u.detach().reshape(1, m)
    try:
        with torch.no_grad():
            gm = make_fx(lambda a, b: step(a, b))(x1, u1)
    except Exception as err:  # noqa: BLE001 - any failure to record means: not supported
        raise UnsupportedStepError(f"recording failed: {err}") from err
    nz = n + m
    w = _Writer(nz, derivatives)
    env: dict[str, object] = {}
    placeholders = []
    F_out = None
    for node in gm.graph.nodes:
        if node.op == "placeholder":
            placeholders.append(node.name)
            if len(placeholders) == 1:
                arr = np.empty((1, n), dtype=object)
                for i in range(n):
                    arr[0, i] = _S(f"x{i}", d=_unit(i, nz) if derivatives else None)
            else:
                arr = np.empty((1, m), dtype=object)
                for j in range(m):
                    arr[0, j] = _S(f"u{j}", d=_unit(n + j, nz) if derivatives else None)
            env[node.name] = arr
        elif node.op == "get_attr":
            env[node.name] = _constant(getattr(gm, node.target))
        elif node.op == "call_function":
            env[node.name] = _call(w, node, env)
        elif node.op == "output":
            F_out = node.args[0]
            F_out = env[F_out.name] if hasattr(F_out, "name") else None
        else:
            raise UnsupportedStepError(node.op)
    shape = getattr(F_out, "shape", None)
    if shape == (1,):  # a scalar function of the row (a reward)
        F_out = F_out.reshape(1, 1)
    elif not isinstance(F_out, np.ndarray) or shape != (1, n):
        raise UnsupportedStepError(f"output of shape {shape} for one row")
    F = [s.v for s in F_out[0]]
    dF = None
    if derivatives:
        dF = [[("0.0" if (s.d is None or s.d[k] is None) else s.d[k]) for k in range(nz)]
              for s in F_out[0]]
    return ScalarProgram(w.lines, F, dF, w.count)


def _unit(k: int, nz: int) -> list:
    d: list = [None] * nz
    d[k] = "1.0"
    return d


def _call(w: _Writer, node, env: dict) -> np.ndarray:
    target = node.target
    name = getattr(target, "__name__", str(target))  # e.g. "add.Tensor"
    base = name.split(".")[0]
    args = [_val(a, env) for a in node.args]
    kw = {k: _val(v, env) for k, v in node.kwargs.items()}
    meta = node.meta.get("val")
    if isinstance(meta, Tensor) and meta.dtype not in (torch.float64, torch.float32,
                                                        torch.bool, torch.int64):
        raise UnsupportedStepError(f"{name} of dtype {meta.dtype}")
    if base in _IDENTITY:
        return _arr(w, args[0])
    if base in _BINARY_OPS or base == "rsub":
        a, b = _arr(w, args[0]), _arr(w, args[1])
        if base == "rsub":
            a, b, base = b, a, "sub"
        alpha = kw.get("alpha", args[2] if len(args) > 2 else None)
        if alpha is not None and alpha != 1:
            b = _elementwise(lambda s: w.binary("mul", s, _lit(alpha)), b)
        return _elementwise(lambda s, t: w.binary(base, s, t), a, b)
    if base in _UNARY:
        return _elementwise(lambda s: w.unary(base, s), _arr(w, args[0]))
    if base == "pow":
        if not isinstance(args[1], (int, float)):
            raise UnsupportedStepError("pow with a tensor exponent")
        return _elementwise(lambda s: w.power(s, args[1]), _arr(w, args[0]))
    if base == "square":
        return _elementwise(lambda s: w.power(s, 2.0), _arr(w, args[0]))
    if base == "where":
        return _elementwise(w.where, *(_arr(w, a) for a in args[:3]))
    if base in ("clamp", "clamp_min", "clamp_max"):
        a = _arr(w, args[0])
        lo = args[1] if base != "clamp_max" and len(args) > 1 else kw.get("min")
        hi = (args[1] if base == "clamp_max" else (args[2] if len(args) > 2 else kw.get("max")))
        if lo is not None:
            a = _elementwise(lambda s, t: w.binary("maximum", s, t), a, _arr(w, lo))
        if hi is not None:
            a = _elementwise(lambda s, t: w.binary("minimum", s, t), a, _arr(w, hi))
        return a
    a = args[0]
    if base == "select":
        out = np.take(a, args[2], axis=args[1])
        if not isinstance(out, np.ndarray):  # one element: keep it a 0-d array
            out = np.array(None, dtype=object)
            out[()] = np.take(a, args[2], axis=args[1])
        return out
    if base == "slice":
        dim = args[1] if len(args) > 1 else 0
        start = args[2] if len(args) > 2 else None
        end = args[3] if len(args) > 3 else None
        step = args[4] if len(args) > 4 else 1
        idx = [slice(None)] * a.ndim
        idx[dim] = slice(start, end, step)
        return a[tuple(idx)]
    if base in ("unsqueeze",):
        return np.expand_dims(a, args[1] % (a.ndim + 1))
    if base in ("squeeze",):
        dims = args[1] if len(args) > 1 else None
        if dims is None:
            return a.reshape([s for s in a.shape if s != 1])
        dims = [dims] if isinstance(dims, int) else dims
        keep = [s for i, s in enumerate(a.shape)
                if not (s == 1 and any(i == d % a.ndim for d in dims))]
        return a.reshape(keep)
    if base in ("view", "reshape", "_unsafe_view"):
        return a.reshape(args[1])
    if base == "expand":
        sizes = [a.shape[i - (len(args[1]) - a.ndim)] if s == -1 else s
                 for i, s in enumerate(args[1])]
        return np.broadcast_to(a, sizes)
    if base == "permute":
        return np.transpose(a, args[1])
    if base in ("t", "numpy_T"):
        return a.T
    if base == "transpose":
        return np.swapaxes(a, args[1], args[2])
    if base in ("stack", "cat"):
        parts = [_arr(w, p) for p in a]
        dim = args[1] if len(args) > 1 else kw.get("dim", 0)
        return np.stack(parts, axis=dim) if base == "stack" else np.concatenate(parts, axis=dim)
    if base == "sum":
        dims = args[1] if len(args) > 1 else kw.get("dim")
        keep = args[2] if len(args) > 2 else kw.get("keepdim", False)
        return _sum(w, a, dims, keep)
    if base in ("mm", "bmm", "matmul"):
        return _matmul(w, a, args[1])
    if base in ("addmm", "baddbmm"):
        beta, alpha = kw.get("beta", 1), kw.get("alpha", 1)
        if beta != 1 or alpha != 1:
            raise UnsupportedStepError(f"{name} with beta/alpha")
        prod = _matmul(w, args[1], args[2])
        return _elementwise(lambda s, t: w.binary("add", s, t), _arr(w, a), prod)
    if base == "select_backward":  # (grad, input sizes, dim, index): grad placed in zeros
        out = _zeros(args[1])
        idx = [slice(None)] * out.ndim
        idx[args[2]] = args[3]
        g = _arr(w, a)
        out[tuple(idx)] = g[()] if g.ndim == 0 else g  # a 0-d array's element, not the array
        return out
    if base in ("scalar_tensor", "full", "zeros", "ones", "full_like", "zeros_like",
                "ones_like", "new_zeros", "new_ones"):
        if isinstance(meta, Tensor):
            value = {"zeros": 0.0, "zeros_like": 0.0, "ones": 1.0, "ones_like": 1.0,
                     "new_zeros": 0.0, "new_ones": 1.0}.get(base)
            if value is None:
                value = args[0] if base == "scalar_tensor" else args[1]
            out = np.empty(tuple(meta.shape), dtype=object)
            for idx in np.ndindex(out.shape):
                out[idx] = _lit(value)
            return out
    raise UnsupportedStepError(name)


def _zeros(shape) -> np.ndarray:
    out = np.empty(tuple(shape), dtype=object)
    for idx in np.ndindex(out.shape):
        out[idx] = _lit(0.0)
    return out


def _val(a, env: dict):
    if hasattr(a, "name") and hasattr(a, "op"):
        return env[a.name]
    if isinstance(a, (list, tuple)):
        return [_val(v, env) for v in a]
    return a
