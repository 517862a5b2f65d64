"""Quadratic models of Q around a nominal trajectory (docs/design.md §4, paper eqs. 3-4).

Both models return, at time step ``k`` and given the value model at ``k+1``, the
*homogeneous* quadratic

    Qt = [[2 Q_0, Q_z^T],
          [Q_z,   Q_zz ]]          (B, 1+n+m, 1+n+m),  z = [x, u],

so that ``Q(z + dz) = 1/2 [1, dz]^T Qt [1, dz]``. The value model is carried the same way,
``Vt = [[2 V_0, V_x^T], [V_x, V_xx]]`` of shape ``(B, 1+n, 1+n)``. Packing the constant, linear
and quadratic terms into one matrix keeps the backward sweep to a few batched matmuls per step.

* :class:`DerivativeModel` - eq. (4): ``Q_z = r_z + F_z^T V'_x``,
  ``Q_zz = r_zz + F_z^T V'_xx F_z (+ V'_x . F_zz)``, batched over problems and time.
  ``F_z`` for all ``B*N`` points comes from ONE forward-mode ``torch.func.jvp`` call over an
  extra leading dimension of ``n+m`` unit tangents, unless the problem supplies
  ``step_jacobians(x, u) -> (F, F_x, F_u)`` (the swimmer's compiled complex-step kernel).
  The reward's gradient and Hessian come from one reverse-over-reverse autograd call with
  the ``n+m`` unit vectors batched. The optional second-order term (full DDP) needs ``F_zz``
  for all points: one nested ``jvp`` over ``(n+m)^2`` directions. No ``vmap`` over points
  is used on purpose: the problem keeps its first leading dimension as the problem index,
  so per-problem parameters (a target of shape ``(B, 2)``) broadcast correctly.
* :class:`CollocationModel` - paper §2.2.2: the values ``q_i = r(z_i) + V'(F(z_i))`` at a cloud
  of points ``z_i = z_k + s * zeta_i`` are fitted by least squares. The offsets ``zeta_i`` are
  a FIXED pattern, so the design matrix is the same at every step and for every problem;
  its pseudo-inverse is computed once (and cached) and the fit of one step is one matmul.
  All ``N*p`` dynamics and reward evaluations of a sweep are one batched call.

Cloud patterns (``e_i`` the unit vectors of the ``n+m`` scaled coordinates):

* ``"minimal"`` (default): the centre, ``+-e_i`` and ``e_i + e_j`` (``i < j``):
  ``p = 1 + 2(n+m) + (n+m)(n+m-1)/2``, exactly the number of unknowns. The design matrix is
  square and invertible, the fit interpolates (exact for a quadratic), and its inverse is
  sparse (at most 4 samples per coefficient: central differences for ``Q_z`` and the
  diagonal, a 4-point stencil for the cross terms), the sparse choice the paper advocates.
  ``Q_z`` and the diagonal of ``Q_zz`` are O(s^2) accurate, the cross terms O(s).
* ``"symmetric"``: the centre, ``+-e_i`` and ``+-(e_i + e_j)``:
  ``p = 1 + 2(n+m) + (n+m)(n+m-1)``, an over-determined least-squares fit, O(s^2) accurate
  in every term, at twice the dynamics evaluations.
* a tensor ``(p, n+m)`` of offsets in scaled units (any cloud in general position).

The code: what both share in :mod:`rhddp.ddp.model_base`, the models in
:mod:`rhddp.ddp.derivative_model` and :mod:`rhddp.ddp.collocation`; this module holds the
registry :data:`Q_MODELS` and the solver's entry points, and re-exports the models' names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from torch import Tensor

from rhddp.ddp.collocation import (  # noqa: F401 (re-exported)
    CollocationCloud,
    CollocationModel,
    cloud_pattern,
    n_unknowns,
)
from rhddp.ddp.derivative_model import DerivativeModel
from rhddp.ddp.model_base import (  # noqa: F401 (re-exported)
    _Batched,
    _homogeneous,
    _jacobian,
    final_value,
    value_grad_hessian,
)
from rhddp.ddp.settings import DDPSettings, QModel

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rhddp.ddp.problem import Problem
    from rhddp.ddp.step_kernels import StepKernels


#: The class that builds each kind of Q-model. A model class offers ``context(n, m, settings,
#: dtype, device)`` (what one solve's models share), ``build(problem, X, U, settings,
#: context)``, ``q_tilde(k, Vt)``, ``r``, ``finite`` / ``finite_t`` and the batch operations
#: of :class:`_Batched`; optionally ``fused_sweep`` (:class:`rhddp.ddp.backward.FusedSweep`).
Q_MODELS: dict[QModel, type[DerivativeModel] | type[CollocationModel]] = {
    QModel.derivatives: DerivativeModel,
    QModel.collocation: CollocationModel,
}


def model_context(n: int, m: int, settings: DDPSettings, dtype, device):
    """The per-solve context of ``settings.q_model`` (the collocation cloud, or None)."""
    return Q_MODELS[QModel(settings.q_model)].context(n, m, settings, dtype, device)


def build_model(problem: Problem, X: Tensor, U: Tensor, settings: DDPSettings, context,
                kernels: StepKernels | None = None):
    """The Q-model of kind ``settings.q_model`` at the nominal X: (B, N+1, n), U: (B, N, m);
    ``kernels``: the solver's compiled loops over the problem's step, for a problem without
    compiled hooks (:mod:`rhddp.ddp.step_kernels`)."""
    return Q_MODELS[QModel(settings.q_model)].build(problem, X, U, settings, context, kernels)
