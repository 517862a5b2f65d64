"""The swimmer task's second-order hook (:class:`rhddp.ddp.problem.SecondOrderTerms`, full DDP,
docs/design.md §4): the step, its Jacobians and ``λᵀ F_zz`` at once, from the compiled adjoint
of :mod:`rhddp.swimmer.kernel_adjoint`, or from torch where the swimmer has no kernel.

Shapes as in :mod:`rhddp.ddp.problem`: ``x (..., n)``, ``u (..., m)``, ``lam (..., n)``; the
results are float64 like :meth:`rhddp.swimmer.task.SwimmerTask.step_jacobians`' and are cast
to ``x``'s dtype.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rhddp.swimmer.model import Swimmer
    from rhddp.swimmer.task import SwimmerTask


def _kernel(swimmer: Swimmer, *tensors: Tensor):
    """The swimmer's compiled kernel (``Swimmer.kernel``) if it may take these tensors, else
    None. The reverse pass of :mod:`rhddp.swimmer.kernel_adjoint` is the exact equations':
    a swimmer with ``equations="rlpy"`` gets its second-order terms from torch."""
    if swimmer.equations != "exact":
        return None
    return swimmer.kernel if swimmer.uses_kernel(*tensors) else None


def _torch_terms(task: SwimmerTask, x: Tensor, u: Tensor, lam: Tensor
                 ) -> tuple[Tensor, Tensor, Tensor]:
    """``(F (P, n), F_z (P, n, n+m), λᵀ F_zz (P, n+m, n+m))`` of rows ``x (P, n)``, ``u (P, m)``,
    ``lam (P, n)`` by torch.func (forward over reverse) of the task's torch step, float64."""
    from rhddp.swimmer.model import Swimmer

    sw = task.swimmer
    if sw.dtype != torch.float64:  # _step and _step_internal_torch are the torch code
        sw = Swimmer(sw.n_links, link_length=sw.link_length.double(),
                     link_mass=sw.link_mass.double(), kn=sw.kn, kt=sw.kt, dt=sw.dt,
                     substeps=sw.substeps, equations=sw.equations, backend="torch")
    step = sw._step_internal_torch if task.coordinates == "internal" else sw._step
    n = x.shape[-1]

    def one(z: Tensor) -> Tensor:
        return step(z[None, :n], z[None, n:])[0]

    def lam_f(z: Tensor, lam_row: Tensor) -> Tensor:
        return (one(z) * lam_row).sum()

    Z = torch.cat((x, u), -1).double()
    F_z = torch.func.vmap(torch.func.jacfwd(one))(Z)
    H = torch.func.vmap(torch.func.jacfwd(torch.func.grad(lam_f)))(Z, lam.double())
    return step(Z[:, :n], Z[:, n:]), F_z, 0.5 * (H + H.transpose(-1, -2))


def step_second_order(task: SwimmerTask, x: Tensor, u: Tensor, lam: Tensor
                      ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``F (..., n)``, ``F_x (..., n, n)``, ``F_u (..., n, m)`` and ``λᵀ F_zz (..., n+m, n+m)``
    of the task's step (absolute or internal coordinates) at ``x (..., n)``, ``u (..., m)``,
    ``lam (..., n)``: the compiled complex step over the kernel's reverse pass, else torch."""
    from rhddp.swimmer import kernel_adjoint

    n, m = x.shape[-1], u.shape[-1]
    batch = x.shape[:-1]
    X = x.detach().reshape(-1, n).to(torch.float64)
    U = u.detach().reshape(-1, m).to(torch.float64)
    L = lam.detach().reshape(-1, n).to(torch.float64)
    kernel = _kernel(task.swimmer, x, u, lam)
    if X.shape[0] == 0:
        F, F_z, H = X.clone(), X.new_zeros(0, n, n + m), X.new_zeros(0, n + m, n + m)
    elif kernel is not None:
        out = kernel_adjoint.step_second_order(kernel, X.numpy(), U.numpy(), L.numpy(),
                                               internal=task.coordinates == "internal")
        F, F_z, H = (torch.from_numpy(a) for a in out)
    else:
        F, F_z, H = _torch_terms(task, X, U, L)
    F, F_z, H = (t.to(x.dtype) for t in (F, F_z, H))
    F_z = F_z.reshape(*batch, n, n + m)
    return F.reshape(*batch, n), F_z[..., :n], F_z[..., n:], H.reshape(*batch, n + m, n + m)


def second_order_sweep(task: SwimmerTask, X: Tensor, U: Tensor, r_tilde: Tensor, Vt_N: Tensor,
                       mu: Tensor):
    """Full DDP's backward sweep in one compiled loop
    (:class:`~rhddp.ddp.problem.SecondOrderSweep`; ``kernel_adjoint.second_order_sweep``):
    ``X (B, N, n)``, ``U (B, N, m)`` the nominal steps, ``r_tilde (B, N, size, size)``,
    ``Vt_N (B, 1+n, 1+n)``, ``mu (B,)`` -> ``(W, Vt_all, y0, info)`` tensors of ``Vt_N``'s
    dtype, or None where the kernel does not apply (then the torch sweep runs)."""
    from rhddp.swimmer import kernel_adjoint

    kernel = _kernel(task.swimmer, X, U, r_tilde, Vt_N)
    if kernel is None or X.shape[0] == 0 or X.shape[1] == 0:
        return None
    np_ = lambda t: t.detach().to(torch.float64).contiguous().numpy()  # noqa: E731
    out = kernel_adjoint.second_order_sweep(kernel, np_(X), np_(U), np_(r_tilde), np_(Vt_N),
                                            np_(mu), internal=task.coordinates == "internal")
    W, Vt_all, y0, info = (torch.from_numpy(a) for a in out)
    return W.to(Vt_N.dtype), Vt_all.to(Vt_N.dtype), y0.to(Vt_N.dtype), info
