"""The planar d-link swimmer in a viscous fluid (docs/design.md §2, paper §3.1).

Notation, fixed for the whole package:

- ``d`` links, absolute state ``x = [x_cm, y_cm, θ_1..θ_d, ẋ_cm, ẏ_cm, θ̇_1..θ̇_d]`` of dimension
  ``n = 4 + 2d``; action ``u = [τ_1..τ_{d−1}]`` (joint torques), ``m = d − 1``.
- Tensors carry leading batch dimensions, then the state/action dimension:
  ``x: (..., n)``, ``u: (..., m)``; leading dimensions of ``x`` and ``u`` broadcast.
- ``t̂_i = (cos θ_i, sin θ_i)``, ``n̂_i = (sin θ_i, −cos θ_i)``, ``e_i = dt̂_i/dθ_i = −n̂_i``.
- Link ``i+1`` hangs off the ``+`` end of link ``i``: the joint between them is at
  ``x_i + ½ l_i t̂_i = x_{i+1} − ½ l_{i+1} t̂_{i+1}``. The nose is the free (``−``) end of link 1.

The derived constants are one object, :class:`rhddp.swimmer.constants.SwimmerConstants`
(``Swimmer.constants``), which the continuous dynamics (:mod:`rhddp.swimmer.dynamics`), the
geometry and energies (:mod:`rhddp.swimmer.geometry`) and the compiled kernels
(:mod:`rhddp.swimmer.kernel`) take. The compiled kernel has one public handle,
:attr:`Swimmer.kernel`, and :meth:`Swimmer.uses_kernel` says whether it takes given tensors.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from rhddp.integrators import rk4_substeps
from rhddp.swimmer.constants import SwimmerConstants
from rhddp.swimmer.coordinates import from_internal, internal_dim, to_internal
from rhddp.swimmer.dynamics import links_first_dynamics
from rhddp.swimmer.geometry import SwimmerGeometry
from rhddp.swimmer.params import SwimmerParams

try:  # the compiled forward kernels are optional: everything falls back to eager torch
    from rhddp.swimmer.kernel import Kernel as _Kernel
except ImportError:  # pragma: no cover - numba missing
    _Kernel = None

BACKENDS = ("auto", "torch", "numba")

#: ``"exact"``: the Euler–Lagrange equations of docs/design.md §2 (the default, the paper's);
#: ``"rlpy"``: the RLPy/GRL ports' equations, with an extra generalized force (the class
#: docstring), on both backends.
EQUATIONS = ("exact", "rlpy")

_DTYPES = (torch.float32, torch.float64)

_DEFAULTS = SwimmerParams()


def _per_link(value: Any, name: str, n_links: int) -> torch.Tensor:
    """A positive, finite scalar or one value per link -> float64 tensor ``(d,)``."""
    try:
        t = torch.as_tensor(value, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise TypeError(f"{name} must be a number or a sequence of numbers, got {value!r}") from exc
    if t.ndim == 0:
        t = t.expand(n_links)
    if t.shape != (n_links,):
        raise ValueError(
            f"{name} must be a scalar or have one value per link ({n_links}), "
            f"got shape {tuple(t.shape)}: {value!r}"
        )
    if not bool(torch.isfinite(t).all()) or bool((t <= 0).any()):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return t.clone()


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return value


class Swimmer(SwimmerGeometry):
    """A planar d-link swimmer: parameters, continuous dynamics, RK4 step and geometry.

    Args:
        n_links: number of links ``d >= 2`` (the paper uses 3 to 10).
        link_length: ``l_i``, a scalar or ``d`` values.
        link_mass: ``m_i``, a scalar or ``d`` values. Inertia ``I_i = m_i l_i² / 12``.
        kn: normal drag coefficient, ``kn > kt > 0``.
        kt: tangential drag coefficient.
        dt: control period, the length of one ``step`` (s).
        substeps: RK4 steps per ``step``: one ``step`` integrates ``substeps`` classical RK4
            steps of ``dt / substeps`` each, ``u`` held (default 1, the paper's setting). More
            substeps keep fast swimmers stable (RK4 at ``dt = 0.05`` blows up some passive
            10-link swimmers spinning at ~8 rad/s; docs/design.md §2). Every path honours it:
            torch, the kernels, the Jacobians and the compiled solver hooks.
        equations: ``"exact"`` (default): the Euler–Lagrange equations of docs/design.md §2,
            which conserve energy without drag. ``"rlpy"``: a studied non-default variant, the
            equations of the public RLPy (2013) and GRL (2016) ports of the authors' code: the
            generalized force on each absolute angle ``θ_i`` gains
            ``+ Σ_k G_ik sin(θ_i − θ_k) θ̇_i θ̇_k``, with ``G = Pᵀ diag(m) P`` where
            ``x̄_i = Σ_k P_ik t̂_k`` are the link centres about the centre of mass
            (``P_ik = B_ik l_k``). Nothing else changes (the centre of mass, drag, torques).
            These equations do not conserve energy (drag-free, zero torque, 3 links, 2 s: the
            kinetic energy changed by factors 0.54 to 2.42 over 32 random starts,
            docs/design.md §2). Both backends compute them; the compiled second-order
            terms of full DDP (:mod:`rhddp.swimmer.hooks_second_order`) come from torch.
        dtype: ``torch.float64`` or ``torch.float32``; inputs must match it.
        backend: ``"auto"`` (default) steps plain CPU tensors with the compiled numba kernel
            and anything that needs autograd or torch.func (``requires_grad``, ``vmap``,
            ``jacfwd``) with the eager torch code; ``"torch"`` always uses torch; ``"numba"``
            requires the kernel. Both compute the same equations (tested to rounding error).

    The parameters' defaults are those of :class:`rhddp.swimmer.params.SwimmerParams`.
    """

    def __init__(
        self,
        n_links: int,
        *,
        link_length: Any = _DEFAULTS.link_length,
        link_mass: Any = _DEFAULTS.link_mass,
        kn: float = _DEFAULTS.kn,
        kt: float = _DEFAULTS.kt,
        dt: float = _DEFAULTS.dt,
        substeps: int = _DEFAULTS.substeps,
        equations: str = "exact",
        dtype: torch.dtype = torch.float64,
        backend: str = "auto",
    ) -> None:
        if isinstance(n_links, bool) or not isinstance(n_links, int):
            raise TypeError(f"n_links must be an int, got {n_links!r}")
        if n_links < 2:
            raise ValueError(f"n_links must be at least 2, got {n_links}")
        if dtype not in _DTYPES:
            raise TypeError(f"dtype must be torch.float32 or torch.float64, got {dtype!r}")
        self.kn = _positive(kn, "kn")
        self.kt = _positive(kt, "kt")
        if not self.kn > self.kt:
            raise ValueError(f"drag must satisfy kn > kt > 0, got kn={kn!r}, kt={kt!r}")
        self.dt = _positive(dt, "dt")
        if isinstance(substeps, bool) or not isinstance(substeps, int):
            raise TypeError(f"substeps must be an int, got {substeps!r}")
        if substeps < 1:
            raise ValueError(f"substeps must be at least 1, got {substeps}")
        self.substeps = substeps
        if equations not in EQUATIONS:
            raise ValueError(f"equations must be one of {EQUATIONS}, got {equations!r}")
        self.equations = equations
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "numba" and _Kernel is None:
            raise ValueError("backend='numba' needs the numba package, which is not installed")
        self.backend = backend
        self.n_links = d = n_links
        self.state_dim = 4 + 2 * d
        self.action_dim = d - 1
        self.dtype = dtype

        # Named slices of the absolute state (docs/design.md §2).
        self.POS = slice(0, 2)
        self.ANG = slice(2, 2 + d)
        self.VEL = slice(2 + d, 4 + d)
        self.ANGVEL = slice(4 + d, 4 + 2 * d)

        self.constants = k = SwimmerConstants.build(
            _per_link(link_length, "link_length", d), _per_link(link_mass, "link_mass", d),
            self.kn, self.kt, dtype)
        self.link_length = k.link_length
        self.link_mass = k.link_mass
        self.inertia = k.inertia
        self.total_mass = k.total_mass
        self._kernel = None
        if _Kernel is not None and backend != "torch":
            self._kernel = _Kernel.of(k, self.dt, self.substeps, equations)

    @property
    def kernel(self):
        """The compiled numba kernel (:class:`rhddp.swimmer.kernel.Kernel`) bound to this
        swimmer's constants and equations, or None (the torch backend, numba missing).
        Whether it may take given tensors: :meth:`uses_kernel`."""
        return self._kernel

    def __repr__(self) -> str:
        return (
            f"Swimmer(n_links={self.n_links}, kn={self.kn}, kt={self.kt}, dt={self.dt}, "
            f"substeps={self.substeps}, equations={self.equations!r}, dtype={self.dtype})"
        )

    # ------------------------------------------------------------------ validation
    def _check(self, t: Any, name: str, dim: int, label: str) -> torch.Tensor:
        self._check_geometry(t, name, dim, label)
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"{name} contains NaN or inf values")
        return t

    def _check_geometry(self, t: Any, name: str = "x", dim: int | None = None,
                        label: str = "absolute state") -> None:
        """Type, dtype and shape checks without a data-dependent finiteness test (cheap, and
        allowed inside torch.func transforms)."""
        dim = self.state_dim if dim is None else dim
        if not isinstance(t, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor of shape (..., {dim}), got {type(t)}")
        if t.dtype != self.dtype:
            raise TypeError(f"{name} has dtype {t.dtype}, but this Swimmer uses {self.dtype}")
        if t.ndim == 0 or t.shape[-1] != dim:
            raise ValueError(
                f"{name} must have shape (..., {dim}) ({label} of a {self.n_links}-link "
                f"swimmer), got {tuple(t.shape)}"
            )

    def check_state(self, x: Any, name: str = "x") -> torch.Tensor:
        """Validate an absolute state tensor ``(..., 4+2d)``; returns it unchanged."""
        return self._check(x, name, self.state_dim, "absolute state")

    def check_action(self, u: Any, name: str = "u") -> torch.Tensor:
        """Validate an action tensor ``(..., d−1)``; returns it unchanged."""
        return self._check(u, name, self.action_dim, "joint torques")

    def _pair(self, x, u, check: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """Validated (or, unchecked, only broadcast) state and action of one batch shape."""
        if check:
            return self._check_pair(x, u)
        if x.shape[:-1] != u.shape[:-1]:
            batch = torch.broadcast_shapes(x.shape[:-1], u.shape[:-1])
            x, u = x.expand(*batch, self.state_dim), u.expand(*batch, self.action_dim)
        return x, u

    def _check_pair(self, x: Any, u: Any, name: str = "x", dim: int | None = None,
                    label: str = "absolute state") -> tuple[torch.Tensor, torch.Tensor]:
        """Validate a state (absolute by default) and an action and broadcast their batches."""
        dim = self.state_dim if dim is None else dim
        self._check(x, name, dim, label)
        self.check_action(u)
        try:
            batch = torch.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        except RuntimeError as exc:
            raise ValueError(
                f"batch shapes of {name} {tuple(x.shape)} and u {tuple(u.shape)} do not broadcast"
            ) from exc
        return x.expand(*batch, dim), u.expand(*batch, self.action_dim)

    # ------------------------------------------------------------------ dynamics
    def dynamics(self, x: torch.Tensor, u: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """Continuous-time dynamics ``xdot = f(x, u)`` (docs/design.md §2).

        Args:
            x: ``(..., 4+2d)`` absolute state.
            u: ``(..., d−1)`` joint torques.
            check: validate shapes, dtype and finiteness (turn off inside torch.func
                transforms and in solvers, which detect non-finite values themselves).
        Returns:
            ``(..., 4+2d)`` time derivative ``[q̇, q̈]``.
        """
        x, u = self._pair(x, u, check)
        if self.uses_kernel(x, u):
            return self._kernel_call(self._kernel.dynamics, x, u)
        return self._f(x, u)

    def step(self, x: torch.Tensor, u: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """One step of length ``dt`` with ``u`` held constant: ``substeps`` classical RK4 steps
        of ``dt / substeps`` each (one RK4 step by default): ``(..., 4+2d)``."""
        x, u = self._pair(x, u, check)
        if self.uses_kernel(x, u):
            return self._kernel_call(self._kernel.step, x, u)
        return self._step(x, u)

    def step_jacobians(
        self, x: torch.Tensor, u: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The step and its Jacobians in float64: ``x_next, F_x, F_u``.

        Shapes ``(..., n)``, ``(..., n, n)``, ``(..., n, m)``. With the numba kernel:
        complex-step differentiation, exact to rounding error; else ``torch.func.jacfwd`` of
        the torch step. Not differentiable itself.
        """
        x, u = self._check_pair(x, u)
        return self._jacobians(x, u, internal=False)

    def step_internal(self, z: torch.Tensor, u: torch.Tensor, *, check: bool = True):
        """One step in internal coordinates (docs/design.md §3): ``z (..., 2d+3)`` ->
        ``(..., 2d+3)``.

        Well defined because the dynamics are equivariant under rigid motions: ``z`` is placed
        at any pose (here the nose at the origin, ``θ_1 = 0``), stepped, and mapped back.
        """
        if check:
            z, u = self._check_internal_pair(z, u)
        if self.uses_kernel(z, u):
            Z = z.reshape(-1, z.shape[-1]).contiguous().numpy()
            U = u.reshape(-1, self.action_dim).contiguous().numpy()
            return torch.from_numpy(self._kernel.step(Z, U, internal=True)).reshape(z.shape)
        return self._step_internal_torch(z, u)

    def step_internal_jacobians(self, z: torch.Tensor, u: torch.Tensor):
        """:meth:`step_internal` and its Jacobians ``F_z (..., nz, nz)``, ``F_u (..., nz, m)``."""
        z, u = self._check_internal_pair(z, u)
        return self._jacobians(z, u, internal=True)

    def _step_internal_torch(self, z: torch.Tensor, u: torch.Tensor) -> torch.Tensor:

        x, target = from_internal(self, z, check=False)
        return to_internal(self, self._step(x, u), target, check=False)

    def _check_internal_pair(self, z, u):
        return self._check_pair(z, u, "z", internal_dim(self.n_links), "internal state")

    def _jacobians(self, x: torch.Tensor, u: torch.Tensor, internal: bool):
        n, m, batch = x.shape[-1], self.action_dim, x.shape[:-1]
        X = x.detach().reshape(-1, n).to(torch.float64)
        U = u.detach().reshape(-1, m).to(torch.float64)
        if X.shape[0] == 0:
            xn, jac = X.clone(), X.new_zeros(0, n, n + m)
        elif self._kernel is not None:
            xn, jac = self._kernel.step_jacobian(X.numpy(), U.numpy(), internal=internal)
            xn, jac = torch.from_numpy(xn), torch.from_numpy(jac)
        else:
            sw = self if self.dtype == torch.float64 else Swimmer(
                self.n_links, link_length=self.link_length.double(),
                link_mass=self.link_mass.double(), kn=self.kn, kt=self.kt, dt=self.dt,
                substeps=self.substeps, equations=self.equations, backend="torch")
            fn = sw._step_internal_torch if internal else sw._step
            xu = torch.cat((X, U), -1)
            one = lambda v: fn(v[None, :n], v[None, n:])[0]  # noqa: E731
            jac = torch.func.vmap(torch.func.jacfwd(one))(xu)
            xn = fn(X, U)
        jac = jac.reshape(*batch, n, n + m)
        return xn.reshape(*batch, n), jac[..., :n], jac[..., n:]

    def uses_kernel(self, *tensors: torch.Tensor) -> bool:
        """Whether the compiled kernel may take these tensors: CPU, no gradients, no functorch
        wrappers or forward-mode tangents (the kernel would drop them)."""
        if self._kernel is None or any(t.device.type != "cpu" for t in tensors):
            return False
        if any(t.requires_grad for t in tensors):
            if self.backend == "numba":
                raise ValueError("backend='numba' cannot propagate gradients; use 'auto'")
            return False
        wrapped = torch._C._functorch.is_functorch_wrapped_tensor
        if any(wrapped(t) for t in tensors):
            return False
        unpack = torch.autograd.forward_ad.unpack_dual
        return all(unpack(t).tangent is None for t in tensors)

    def _kernel_call(self, fn, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        batch = x.shape[:-1]
        X = x.reshape(-1, self.state_dim).contiguous().numpy()
        U = u.reshape(-1, self.action_dim).contiguous().numpy()
        return torch.from_numpy(fn(X, U)).reshape(*batch, self.state_dim)

    def _f(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``f`` on ``(..., n)``, ``(..., m)`` with equal batch shapes (no checks)."""
        batch = x.shape[:-1]
        xt = x.reshape(-1, self.state_dim).T
        ut = u.reshape(-1, self.action_dim).T
        return self._f_links_first(xt, ut).T.reshape(*batch, self.state_dim)

    def _step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``substeps`` RK4 steps on ``(..., n)``, ``(..., m)`` with equal batch shapes (no checks).

        The four stages run in the links-first layout ``(n, B)``, where every per-link row
        is contiguous: transposed once in, once out.
        """
        batch = x.shape[:-1]
        xt = x.reshape(-1, self.state_dim).T.contiguous()
        ut = u.reshape(-1, self.action_dim).T.contiguous()
        out = rk4_substeps(self._f_links_first, xt, ut, self.dt, self.substeps)
        return out.T.reshape(*batch, self.state_dim)

    def _f_links_first(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """``f`` in the links-first layout: ``x: (n, B)``, ``u: (m, B)`` -> ``(n, B)``."""
        return links_first_dynamics(self.constants, x, u, self.equations)
