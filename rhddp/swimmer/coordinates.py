"""Internal coordinates (docs/design.md §3, paper §3.2): what controllers and value functions see.

The heading and the world position are removed. With ``t̂_1, n̂_1`` the axes of link 1 and the
origin at the nose, the internal state of a ``d``-link swimmer is (dimension ``2d + 3``)::

    z = [p_t, p_n,  θ̂_1 … θ̂_{d−1},  v_t, v_n,  θ̇_1 … θ̇_d]
         target     relative angles  CoM velocity  angular velocities
         (in the nose-link frame)    θ̂_j = θ_{j+1} − θ_j   (in the nose-link frame)

so that in internal space the target is the origin and the reward depends on ``z[..., :2]``
and ``u`` only. ``to_internal`` is invariant to rigid motions of swimmer + target;
``from_internal`` inverts it up to that motion, placing the nose and link 1 at a given pose.
Relative angles are plain differences, not wrapped: the map stays smooth and exactly
invertible.
"""

from __future__ import annotations

from typing import Any

import torch

# Named slices of the internal state of a d-link swimmer.


def internal_dim(n_links: int) -> int:
    return 2 * n_links + 3


def internal_slices(n_links: int) -> dict[str, slice]:
    """``TARGET``, ``REL_ANG``, ``VEL``, ``ANGVEL`` slices of the internal state."""
    d = n_links
    return {
        "TARGET": slice(0, 2),
        "REL_ANG": slice(2, d + 1),
        "VEL": slice(d + 1, d + 3),
        "ANGVEL": slice(d + 3, 2 * d + 3),
    }


def _check_points(t: Any, name: str, dtype: torch.dtype) -> torch.Tensor:
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor of shape (..., 2), got {type(t)}")
    if t.dtype != dtype:
        raise TypeError(f"{name} has dtype {t.dtype}, but the swimmer uses {dtype}")
    if t.ndim == 0 or t.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2), got {tuple(t.shape)}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name} contains NaN or inf values")
    return t


def _frame(theta1: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    c, s = torch.cos(theta1), torch.sin(theta1)
    return torch.stack((c, s), -1), torch.stack((s, -c), -1)  # t̂_1, n̂_1


def to_internal(swimmer, x: torch.Tensor, target: torch.Tensor, *, check: bool = True):
    """Absolute state ``x (..., 4+2d)`` and target ``(..., 2)`` -> internal ``z (..., 2d+3)``."""
    if check:
        swimmer.check_state(x)
        _check_points(target, "target", swimmer.dtype)
    if check:
        try:
            torch.broadcast_shapes(x.shape[:-1], target.shape[:-1])
        except RuntimeError as exc:
            raise ValueError(
                f"batch shapes of x {tuple(x.shape)} and target {tuple(target.shape)} "
                "do not broadcast"
            ) from exc
    t1, n1 = _frame(x[..., 2])
    p = target - swimmer.nose(x, check=False)
    v = x[..., swimmer.VEL]
    th = x[..., swimmer.ANG]
    p_local = torch.stack(((p * t1).sum(-1), (p * n1).sum(-1)), -1)
    v_local = torch.stack(((v * t1).sum(-1), (v * n1).sum(-1)), -1)
    p_local, v_local = torch.broadcast_tensors(p_local, v_local)
    return torch.cat((p_local, th[..., 1:] - th[..., :-1], v_local, x[..., swimmer.ANGVEL]), -1)


def from_internal(swimmer, z: torch.Tensor, pose: Any = None, *, check: bool = True):
    """Internal ``z (..., 2d+3)`` -> ``(x (..., 4+2d), target (..., 2))``.

    Args:
        pose: ``(..., 3)`` = nose position and ``θ_1``, where to put the swimmer; default the
            origin with ``θ_1 = 0``. Any pose gives the same internal state back.
    """
    d = swimmer.n_links
    if check:
        if not isinstance(z, torch.Tensor) or z.dtype != swimmer.dtype:
            raise TypeError(f"z must be a {swimmer.dtype} torch.Tensor, got {z!r:.80}")
        if z.ndim == 0 or z.shape[-1] != internal_dim(d):
            raise ValueError(
                f"z must have shape (..., {internal_dim(d)}) (internal state of a {d}-link "
                f"swimmer), got {tuple(z.shape)}"
            )
        if not bool(torch.isfinite(z).all()):
            raise ValueError("z contains NaN or inf values")
    if pose is None:
        pose = torch.zeros(3, dtype=z.dtype)
    if check:
        try:
            pose = torch.as_tensor(pose, dtype=z.dtype)
        except (TypeError, ValueError, RuntimeError) as exc:
            raise TypeError(f"pose must be a (..., 3) tensor or sequence, got {pose!r}") from exc
        if pose.ndim == 0 or pose.shape[-1] != 3:
            raise ValueError(
                f"pose must have shape (..., 3) (nose x, nose y, θ_1), got {tuple(pose.shape)}"
            )
        if not bool(torch.isfinite(pose).all()):
            raise ValueError("pose contains NaN or inf values")
        try:
            torch.broadcast_shapes(z.shape[:-1], pose.shape[:-1])
        except RuntimeError as exc:
            raise ValueError(
                f"batch shapes of z {tuple(z.shape)} and pose {tuple(pose.shape)} do not broadcast"
            ) from exc
    else:
        pose = torch.as_tensor(pose, dtype=z.dtype)
    sl = internal_slices(d)
    batch = torch.broadcast_shapes(z.shape[:-1], pose.shape[:-1])
    z, pose = z.expand(*batch, z.shape[-1]), pose.expand(*batch, 3)
    theta1 = pose[..., 2]
    rel = z[..., sl["REL_ANG"]]
    th = torch.cat((theta1[..., None], theta1[..., None] + torch.cumsum(rel, -1)), -1)
    t1, n1 = _frame(theta1)
    p_l, v_l = z[..., sl["TARGET"]], z[..., sl["VEL"]]
    nose = pose[..., :2]
    x = torch.cat(
        (torch.zeros_like(nose), th, v_l[..., :1] * t1 + v_l[..., 1:] * n1,
         z[..., sl["ANGVEL"]]),
        -1,
    )
    # place the CoM so that the nose lands on the requested point
    x = torch.cat((nose - swimmer.nose(x, check=False), x[..., 2:]), -1)
    target = nose + p_l[..., :1] * t1 + p_l[..., 1:] * n1
    return x, target
