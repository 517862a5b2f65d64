"""Compiled loops over a problem's own step, for problems without compiled hooks
(docs/design.md §4, "The generic path").

A problem written as plain torch code (:class:`~rhddp.ddp.problem.Problem`) pays eager torch's
per-operation overhead (microseconds) on every one of its operations, and the solver's
rollouts are sequential in time: a line search of ``N`` steps calls ``step`` ``N`` times on a
few dozen rows, whatever the batch. Here the step is recorded once as scalar code
(:mod:`rhddp.ddp.scalar_program`) and compiled with numba into four loops:

* ``open_loop(x0, U)``: the initial rollout (:func:`rhddp.ddp.forward.rollout`);
* ``policy(X, U_ff, K)``: the line search's closed-loop rollouts of every step size
  (:func:`rhddp.ddp.forward.line_search`, paper eq. 7);
* ``step(X, U)``: the step at many points (the collocation cloud);
* ``jacobians(X, U)``: the step and its Jacobians ``F_x, F_u`` at many points, by forward-mode
  differentiation of the scalar code (the derivative Q-model, eq. 4).

They compute what ``problem.step`` computes, up to rounding (the same operations, but libm's
``sin`` is not torch's, and torch divides by a scalar through its reciprocal).

When they are used (:func:`step_kernels`): CPU float64 tensors without autograd, a problem
that offers none of the compiled hooks for the same work, a step of at least
:data:`MIN_TORCH_OPS` torch operations per call (below that eager torch is cheap enough and
compiling does not pay), a step the recorder understands, and a compiled step that agrees
with ``problem.step`` at the solve's own initial states and actions (checked at every solve,
so a problem whose constants changed is recorded again). :func:`disabled` turns them off.
"""

from __future__ import annotations

import contextlib
import functools
import getpass
import hashlib
import importlib.util
import math
import os
import sys
import tempfile
import weakref
from collections.abc import Iterator
from pathlib import Path

import numba
import numpy as np
import torch
from torch import Tensor
from torch.overrides import TorchFunctionMode

from rhddp.ddp.problem import (
    CloudSamples,
    OpenLoopRollout,
    PolicyRollout,
    StepJacobians,
    capability,
)
from rhddp.ddp.qmodel import value_grad_hessian
from rhddp.ddp.scalar_program import ScalarProgram, UnsupportedStepError, scalar_program

#: The fewest torch calls in one ``step`` for which the compiled loops are used.
MIN_TORCH_OPS = 32
_ENABLED = [True]
_KERNELS: dict[str, dict[str, object]] = {}  # compiled functions by the program's source
_BY_PROBLEM: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_HOOKS = (OpenLoopRollout, PolicyRollout, CloudSamples, StepJacobians)


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Within the block the solver uses its eager torch loops only (a reference for tests
    and benchmarks)."""
    _ENABLED.append(False)
    try:
        yield
    finally:
        _ENABLED.pop()


class _Count(TorchFunctionMode):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def __torch_function__(self, func, types, args=(), kwargs=None):
        self.calls += 1
        return func(*args, **(kwargs or {}))


def torch_ops(step, x: Tensor, u: Tensor) -> int:
    """The number of torch calls of one ``step(x, u)`` (x: (b, n), u: (b, m))."""
    with torch.no_grad(), _Count() as count:
        step(x, u)
    return count.calls


def _sources(p: ScalarProgram, n: int, m: int) -> dict[str, str]:
    """The four kernels' source code around the program's statements."""
    def body(indent: str) -> str:
        return "".join(f"{indent}{line}\n" for line in p.lines)

    def advance(indent: str) -> str:
        tmp = "".join(f"{indent}n{i} = {f}\n" for i, f in enumerate(p.F))
        return tmp + "".join(f"{indent}x{i} = n{i}\n" for i in range(n))

    load_x = lambda src, ind: "".join(f"{ind}x{i} = {src}{i}]\n" for i in range(n))  # noqa: E731
    store_x = lambda dst, ind: "".join(f"{ind}{dst}{i}] = x{i}\n" for i in range(n))  # noqa: E731
    src = {}
    src["open_loop"] = (
        "def open_loop(X0, U, Xs):\n"
        "    for r in range(U.shape[0]):\n"
        + load_x("X0[r, ", "        ") + store_x("Xs[r, 0, ", "        ")
        + "        for t in range(U.shape[1]):\n"
        + "".join(f"            u{j} = U[r, t, {j}]\n" for j in range(m))
        + body("            ") + advance("            ")
        + store_x("Xs[r, t + 1, ", "            ")
    )
    gain = lambda j: " + ".join(f"K[b, t, {j}, {i}] * d{i}" for i in range(n))  # noqa: E731
    src["policy"] = (
        "def policy(X, U_ff, K, Xh, Uh):\n"
        "    for b in range(U_ff.shape[0]):\n"
        "        for a in range(U_ff.shape[1]):\n"
        + load_x("X[b, 0, ", "            ") + store_x("Xh[b, a, 0, ", "            ")
        + "            for t in range(U_ff.shape[2]):\n"
        + "".join(f"                d{i} = x{i} - X[b, t, {i}]\n" for i in range(n))
        + "".join(f"                u{j} = U_ff[b, a, t, {j}] + ({gain(j)})\n"
                  f"                Uh[b, a, t, {j}] = u{j}\n" for j in range(m))
        + body("                ") + advance("                ")
        + store_x("Xh[b, a, t + 1, ", "                ")
    )
    src["step"] = (
        "def step(X, U, F):\n"
        "    for r in range(X.shape[0]):\n" + _load_row(n, m) + body("        ")
        + "".join(f"        F[r, {i}] = {f}\n" for i, f in enumerate(p.F))
    )
    return src


def _load_row(n: int, m: int) -> str:
    """The statements that load row ``r`` of ``X`` (and of ``U``, m > 0) into the inputs."""
    return ("".join(f"        x{i} = X[r, {i}]\n" for i in range(n))
            + "".join(f"        u{j} = U[r, {j}]\n" for j in range(m)))


def _reward_source(p: ScalarProgram, n: int, m: int, name: str) -> str:
    """A scalar function of the rows: ``reward(X, U, R)`` or ``final(X, R)``."""
    load = _load_row(n, m if name == "reward" else 0)
    head = "def reward(X, U, R):\n" if name == "reward" else "def final(X, R):\n"
    return (head + "    for r in range(X.shape[0]):\n" + load
            + "".join(f"        {line}\n" for line in p.lines) + f"        R[r] = {p.F[0]}\n")


def _jacobian_source(p: ScalarProgram, n: int, m: int, name: str = "jacobians") -> str:
    load = _load_row(n, m)
    out = "".join(f"        F[r, {i}] = {f}\n" for i, f in enumerate(p.F))
    out += "".join(f"        J[r, {i}, {k}] = {d}\n"
                   for i, row in enumerate(p.dF) for k, d in enumerate(row))
    return (f"def {name}(X, U, F, J):\n"
            "    for r in range(X.shape[0]):\n" + load
            + "".join(f"        {line}\n" for line in p.lines) + out)


def cache_dir() -> Path:
    """Where the generated kernels' sources (and numba's cache of their machine code) are
    kept between processes: ``$RHDDP_KERNEL_CACHE``, else ``rhddp_kernels_<user>`` in the
    temporary directory. A file is named by the hash of its source, so it never goes stale."""
    env = os.environ.get("RHDDP_KERNEL_CACHE")
    if env:
        return Path(env)
    try:
        user = getpass.getuser()
    except Exception:  # noqa: BLE001 - no login name: the uid will do
        user = str(os.getuid()) if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"rhddp_kernels_{user}"


def _compile(source: str, name: str, in_memory: bool = False):
    """The numba function ``name`` defined by ``source``, compiled once per source: in this
    process (a dict) and across processes (numba's file cache beside a source file)."""
    key = hashlib.sha1(source.encode()).hexdigest() + ("m" if in_memory else "")
    entry = _KERNELS.get(key)
    if entry is None:
        header = ("import math\nimport numba\nimport numpy as np\n\n\n"
                  "@numba.njit(cache=True, nogil=True, error_model=\"numpy\")\n")
        try:
            if in_memory:
                raise OSError("in memory")
            folder = cache_dir()
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"k_{name}_{key[:16]}.py"
            if not path.exists():
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(header + source)
                os.replace(tmp, path)  # atomic: concurrent processes write the same text
            spec = importlib.util.spec_from_file_location(path.stem, path)
            module = importlib.util.module_from_spec(spec)
            # registered, so that numba's cache records and finds the module by its name
            sys.modules[path.stem] = module
            spec.loader.exec_module(module)
            fn = getattr(module, name)
        except OSError:  # no writable cache: compile in memory
            scope: dict[str, object] = {"math": math, "np": np}
            exec(compile(source, f"<rhddp step kernel {name} {key[:8]}>", "exec"), scope)  # noqa: S102
            fn = numba.njit(nogil=True, error_model="numpy")(scope[name])
        entry = _KERNELS[key] = {"fn": fn}
        if len(_KERNELS) > 256:
            _KERNELS.pop(next(iter(_KERNELS)))
    return entry["fn"]


class StepKernels:
    """The compiled loops over one recorded step (module docstring). Tensors are CPU float64;
    the jacobian kernel is recorded and compiled on first use."""

    def __init__(self, step, program: ScalarProgram, n: int, m: int, at: tuple[Tensor, Tensor],
                 rewards: tuple[ScalarProgram, ...] | None = None):
        self.n, self.m = n, m
        self._step_fn, self._at = step, at
        self._src = _sources(program, n, m)
        #: the reward and final reward are compiled too (recorded on one row: no
        #: per-problem parameters); else None and they stay the problem's torch code
        self.rewards = rewards is not None
        if rewards is not None:
            self._src["reward"] = _reward_source(rewards[0], n, m, "reward")
            self._src["final"] = _reward_source(rewards[1], n, m, "final")
        #: the final reward's gradient and Hessian compiled too (forward mode over the
        #: recorded reverse-mode gradient), for the final value model
        self.final_derivatives = rewards is not None and len(rewards) > 2
        if self.final_derivatives:
            self._src["final_derivs"] = _jacobian_source(rewards[2], n, m, "final_derivs")
        self._fns: dict[str, object] = {}
        self._jac_src: str | None = None
        self.in_memory = False  # True: compiled without numba's file cache

    def _fn(self, name: str):
        fn = self._fns.get(name)
        if fn is None:
            if name == "jacobians":
                if self._jac_src is None:
                    p = scalar_program(self._step_fn, self.n, self.m, *self._at, derivatives=True)
                    self._jac_src = _jacobian_source(p, self.n, self.m)
                fn = _compile(self._jac_src, name, self.in_memory)
            else:
                fn = _compile(self._src[name], name, self.in_memory)
            self._fns[name] = fn
        return fn

    def open_loop(self, x0: Tensor, U: Tensor) -> Tensor:
        """x0: (B, n), U: (B, N, m) -> X (B, N+1, n)."""
        B, N, _ = U.shape
        Xs = np.empty((B, N + 1, self.n))
        self._fn("open_loop")(_np(x0), _np(U), Xs)
        return torch.from_numpy(Xs)

    def policy(self, X: Tensor, U_ff: Tensor, K: Tensor) -> tuple[Tensor, Tensor]:
        """X: (B, N+1, n), U_ff: (B, A, N, m), K: (B, N, m, n) -> X^ (B, A, N+1, n),
        U^ (B, A, N, m) with ``u_t = U_ff[:, a, t] + K_t (x_t - X_t)``."""
        B, A, N, m = U_ff.shape
        Xh, Uh = np.empty((B, A, N + 1, self.n)), np.empty((B, A, N, m))
        self._fn("policy")(_np(X), _np(U_ff), _np(K), Xh, Uh)
        return torch.from_numpy(Xh), torch.from_numpy(Uh)

    def step(self, X: Tensor, U: Tensor) -> Tensor:
        """X: (..., n), U: (..., m) with the same leading dims -> F (..., n)."""
        lead = X.shape[:-1]
        F = np.empty((math.prod(lead), self.n))
        self._fn("step")(_np(X.reshape(-1, self.n)), _np(U.reshape(-1, self.m)), F)
        return torch.from_numpy(F).view(*lead, self.n)

    def reward(self, X: Tensor, U: Tensor) -> Tensor:
        """X: (..., n), U: (..., m) -> the problem's reward (...)."""
        lead = X.shape[:-1]
        R = np.empty(math.prod(lead))
        self._fn("reward")(_np(X.reshape(-1, self.n)), _np(U.reshape(-1, self.m)), R)
        return torch.from_numpy(R).view(lead)

    def final_reward(self, X: Tensor) -> Tensor:
        """X: (..., n) -> the problem's final reward (...)."""
        lead = X.shape[:-1]
        R = np.empty(math.prod(lead))
        self._fn("final")(_np(X.reshape(-1, self.n)), R)
        return torch.from_numpy(R).view(lead)

    def final_reward_derivatives(self, X: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """X: (..., n) -> r (...), r_x (..., n), r_xx (..., n, n) (symmetrized) of the final
        reward."""
        lead, n = X.shape[:-1], self.n
        P = math.prod(lead)
        G, J = np.empty((P, n)), np.empty((P, n, n + self.m))
        Xf = _np(X.reshape(-1, n))
        self._fn("final_derivs")(Xf, np.zeros((P, self.m)), G, J)
        H = torch.from_numpy(J[:, :, :n]).view(*lead, n, n)
        return (self.final_reward(X), torch.from_numpy(G).view(*lead, n),
                0.5 * (H + H.transpose(-1, -2)))

    def jacobians(self, X: Tensor, U: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """X: (..., n), U: (..., m) -> F (..., n), F_x (..., n, n), F_u (..., n, m)."""
        lead, n = X.shape[:-1], self.n
        P = math.prod(lead)
        F, J = np.empty((P, n)), np.empty((P, n, n + self.m))
        self._fn("jacobians")(_np(X.reshape(-1, n)), _np(U.reshape(-1, self.m)), F, J)
        J = torch.from_numpy(J).view(*lead, n, n + self.m)
        return torch.from_numpy(F).view(*lead, n), J[..., :n], J[..., n:]


def _np(t: Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


def step_kernels(problem, x0: Tensor, U0: Tensor) -> StepKernels | None:
    """The compiled loops for ``problem`` in a solve from x0: (B, n), U0: (B, N, m), or None
    where they do not apply (module docstring)."""
    if (not _ENABLED[-1] or x0.device.type != "cpu" or x0.dtype != torch.float64
            or U0.dtype != torch.float64 or x0.requires_grad or U0.requires_grad
            or U0.shape[1] == 0):
        return None
    if any(capability(problem, hook) is not None for hook in _HOOKS):
        return None  # the problem's own compiled code serves (and its results stay its own)
    n, m = x0.shape[-1], U0.shape[-1]
    u0 = U0[:, 0]
    try:
        entry = _BY_PROBLEM.get(problem)
    except TypeError:  # not hashable / weak-referenceable: no memory between solves
        entry = None
    recorded = entry is None
    if entry is None:
        try:
            few = torch_ops(problem.step, x0[:1], u0[:1]) < MIN_TORCH_OPS
        except Exception:  # noqa: BLE001 - e.g. a per-problem parameter needs all B rows
            few = True
        if few:
            return _remember(problem, False)
        try:
            program = scalar_program(problem.step, n, m, x0[0], u0[0])
        except UnsupportedStepError:
            return _remember(problem, False)
        try:
            rewards = (scalar_program(problem.reward, n, m, x0[0], u0[0]),
                       scalar_program(lambda x, u: problem.final_reward(x), n, m, x0[0], u0[0]))
        except UnsupportedStepError:  # e.g. a per-problem target: the torch rewards serve
            rewards = None
        if rewards is not None:
            try:
                rewards += (scalar_program(_final_gradient(problem), n, m, x0[0], u0[0],
                                           derivatives=True),)
            except UnsupportedStepError:
                pass
        entry = StepKernels(problem.step, program, n, m, (x0[0].clone(), u0[0].clone()),
                            rewards)
        _remember(problem, entry)
    if entry is False:
        return None
    agrees = _agrees(problem, entry, x0, u0, full=recorded)
    if agrees is None and not entry.in_memory:  # a kernel that did not load: compile afresh
        entry.in_memory, entry._fns = True, {}
        agrees = _agrees(problem, entry, x0, u0, full=True)
    if not agrees:
        _remember(problem, None)  # record again next time (the problem may have changed)
        return None
    return entry


def _final_gradient(problem):
    """One row's gradient of the final reward, (1, n) -> (1, n), by reverse mode (recorded by
    :func:`scalar_program` as the ATen operations autograd runs)."""
    def grad(x: Tensor, u: Tensor) -> Tensor:
        return torch.func.grad(lambda z: problem.final_reward(z[None])[0])(x[0])[None]
    return grad


def _remember(problem, entry):
    with contextlib.suppress(TypeError):
        _BY_PROBLEM[problem] = entry
    return None if entry is False else entry


def _agrees(problem, kernels: StepKernels, x0: Tensor, u0: Tensor,
            full: bool = True) -> bool | None:
    """The compiled step (and rewards) equal the problem's to rounding at the solve's initial
    rows and at a spread of points around them; ``full``: the final reward's derivatives too
    (once, when recorded: they come from the same recorded function). None: a kernel failed
    to run."""
    g = torch.Generator().manual_seed(0)
    dx = torch.randn(3, *x0.shape, generator=g, dtype=x0.dtype)
    du = torch.randn(3, *u0.shape, generator=g, dtype=u0.dtype)
    scale = 1.0 + x0.abs().amax(0)
    X = torch.cat([x0[None], x0 + 0.1 * scale * dx]).transpose(0, 1)  # (B, 4, n), batch first
    U = torch.cat([u0[None], u0 + 0.1 * (1.0 + u0.abs()) * du]).transpose(0, 1)
    with torch.no_grad():
        pairs = [(problem.step(X, U), lambda: kernels.step(X, U))]
        if kernels.rewards:
            pairs += [(problem.reward(X, U), lambda: kernels.reward(X, U)),
                      (problem.final_reward(X), lambda: kernels.final_reward(X))]
    if full and kernels.final_derivatives:
        _, g, H = value_grad_hessian(problem.final_reward, X)
        derivs = functools.cache(lambda: kernels.final_reward_derivatives(X))  # run once
        pairs += [(g, lambda: derivs()[1]), (H, lambda: derivs()[2])]
    for ref, compiled in pairs:
        try:
            got = compiled()
        except Exception:  # noqa: BLE001 - a kernel that cannot run is not used
            return None
        ok_ref = torch.isfinite(ref)
        if got.shape != ref.shape or not bool((ok_ref == torch.isfinite(got)).all()):
            return False
        err = (got - ref).abs()[ok_ref]
        if not bool((err <= 1e-9 * (1.0 + ref.abs()[ok_ref])).all()):
            return False
    return True
