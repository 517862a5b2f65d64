"""The swimmer's reward, paper eq. (8), as pure functions (docs/design.md §3).

``r(x, u) = −cx |p|² / sqrt(|p|² + 1) − cu |u|²``, with ``p = target − x_nose``: linear in
``|p|`` far from the target (steady swimming), quadratic near it (braking and stopping).
Rewards are maximized. Shapes: ``p: (..., 2)``, ``u: (..., m)`` -> ``(...,)``.

``form`` picks the target term: ``"paper"`` (default) is eq. (8); ``"rlpy"`` is the public
RLPy port's ``−cx |p|² / (|p| + 1)`` (a studied non-default variant, docs/design.md §3),
with the same far (``≈ |p|``) and near (``≈ |p|²``) behaviour. It is RLPy's alone: GRL's
swimmer, which shares RLPy's equations of motion, rewards the centre of mass's distance ``d``
instead (first ``−|x_cm|²``, since 2019 ``−cx d² / sqrt(d² + 1) − cu |u|²``, eq. (8)'s shape).
"""

from __future__ import annotations

import torch

from rhddp.swimmer.params import CU, CX

#: The target term's forms: eq. (8) (the default) and the RLPy port's variant.
REWARD_FORMS = ("paper", "rlpy")


def _check_form(form: str) -> None:
    if form not in REWARD_FORMS:
        raise ValueError(f"reward form must be one of {REWARD_FORMS}, got {form!r}")


def target_reward(p: torch.Tensor, cx: float = CX, *, form: str = "paper") -> torch.Tensor:
    """``−cx |p|² / sqrt(|p|² + 1)``, eq. (8)'s first term (``form="rlpy"``:
    ``−cx |p|² / (|p| + 1)``): ``p (..., 2)`` -> ``(...,)``."""
    _check_form(form)
    p2 = (p * p).sum(-1)
    if form == "rlpy":
        return -cx * p2 / (torch.sqrt(p2) + 1.0)
    return -cx * p2 / torch.sqrt(p2 + 1.0)


def target_reward_derivatives(
    p: torch.Tensor, cx: float = CX, *, form: str = "paper"
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`target_reward` and its gradient ``(..., 2)`` and Hessian ``(..., 2, 2)`` in ``p``.

    With ``s = |p|²`` and ``g(s) = s / sqrt(s + 1)``: ``g' = (s + 2) / (2 (s + 1)^{3/2})``,
    ``g'' = −(s + 4) / (4 (s + 1)^{5/2})``; ``∇ = −cx 2 g' p``, ``∇² = −cx (2 g' I + 4 g'' p pᵀ)``.
    ``form="rlpy"``, with ``r = |p|`` and ``a(r) = (r + 2) / (r + 1)²``: ``∇ = −cx a p``,
    ``∇² = −cx (a I + (a'(r) / r) p pᵀ)``, ``a'(r) / r = −(r + 3) / (r (r + 1)³)`` (its
    ``p pᵀ`` term vanishes at ``p = 0``, where the reward is twice differentiable).
    """
    _check_form(form)
    if form == "rlpy":
        return _rlpy_target_reward_derivatives(p, cx)
    s = (p * p).sum(-1)
    q = s + 1.0
    sq = torch.sqrt(q)
    g1 = (s + 2.0) / (2.0 * q * sq)
    g2 = -(s + 4.0) / (4.0 * q * q * sq)
    value = -cx * s / sq
    grad = (-2.0 * cx * g1)[..., None] * p
    eye = torch.eye(2, dtype=p.dtype, device=p.device)
    hess = -cx * (2.0 * g1[..., None, None] * eye
                  + 4.0 * g2[..., None, None] * p[..., :, None] * p[..., None, :])
    return value, grad, hess


def _rlpy_target_reward_derivatives(p: torch.Tensor, cx: float):
    r = torch.sqrt((p * p).sum(-1))
    q = r + 1.0
    a = (r + 2.0) / (q * q)
    # a'(r)/r · p pᵀ = −(r + 3)/(q³) · (p/r) pᵀ: finite as r -> 0 (p/r is a unit vector)
    unit = p / r.clamp_min(torch.finfo(p.dtype).tiny)[..., None]
    b = -(r + 3.0) / (q * q * q)
    value = -cx * r * r / q
    grad = (-cx * a)[..., None] * p
    eye = torch.eye(2, dtype=p.dtype, device=p.device)
    hess = -cx * (a[..., None, None] * eye
                  + b[..., None, None] * unit[..., :, None] * p[..., None, :])
    return value, grad, hess


def action_cost(u: torch.Tensor, cu: float = CU) -> torch.Tensor:
    """``cu |u|²`` for torques ``u: (..., m)`` -> ``(...,)``."""
    return cu * (u * u).sum(-1)


def reward_from_offset(
    p: torch.Tensor, u: torch.Tensor, cx: float = CX, cu: float = CU, *, form: str = "paper"
) -> torch.Tensor:
    """Eq. (8) (or its ``form``) from the nose-to-target offset ``p (..., 2)`` and torques
    ``u (..., m)``."""
    return target_reward(p, cx, form=form) - action_cost(u, cu)


def swimmer_reward(
    swimmer,
    x: torch.Tensor,
    u: torch.Tensor,
    target: torch.Tensor,
    cx: float = CX,
    cu: float = CU,
) -> torch.Tensor:
    """Eq. (8) on the absolute state ``x (..., n)`` with a target ``(..., 2)`` per sample."""
    return reward_from_offset(target - swimmer.nose(x), u, cx, cu)


def internal_reward(
    z: torch.Tensor, u: torch.Tensor, cx: float = CX, cu: float = CU
) -> torch.Tensor:
    """Eq. (8) on the internal state ``z (..., 2d+3)``: its first two entries are ``p`` in the
    nose-link frame, and ``|p|`` does not depend on the frame."""
    return reward_from_offset(z[..., :2], u, cx, cu)
