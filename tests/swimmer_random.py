"""Random swimmers, states and torques for the swimmer tests (STYLE §13: explicit RNGs).

Every helper takes a ``numpy.random.Generator``; nothing touches global random state.
"""

from __future__ import annotations

import numpy as np
import torch

from rhddp import Swimmer

LINKS = tuple(range(3, 11))  # the paper's 3..10 links
BACKENDS = ("auto", "torch")  # "auto" steps plain CPU tensors with the numba kernel
DTYPES = (torch.float64, torch.float32)


def eps(dtype: torch.dtype) -> float:
    return torch.finfo(dtype).eps


def random_params(rng: np.random.Generator, d: int) -> dict:
    """Per-link lengths and masses, all different, and drag with ``kn > kt > 0``."""
    kt = float(rng.uniform(0.2, 1.0))
    return {
        "link_length": rng.uniform(0.5, 1.5, d).tolist(),
        "link_mass": rng.uniform(0.5, 2.0, d).tolist(),
        "kt": kt,
        "kn": float(kt * rng.uniform(5.0, 30.0)),
    }


def random_swimmer(rng, d, backend="auto", dtype=torch.float64, **kw) -> Swimmer:
    return Swimmer(d, **random_params(rng, d), backend=backend, dtype=dtype, **kw)


def random_state(rng, sw: Swimmer, batch=(), vel_scale=1.0) -> torch.Tensor:
    """A random absolute state: position ~ N(0, 4), angles in (−π, π], velocities ~ N(0, s²)."""
    d = sw.n_links
    pos = rng.normal(0.0, 2.0, (*batch, 2))
    ang = rng.uniform(-np.pi, np.pi, (*batch, d))
    vel = vel_scale * rng.normal(size=(*batch, 2 + d))
    return torch.from_numpy(np.concatenate((pos, ang, vel), -1)).to(sw.dtype)


def random_action(rng, sw: Swimmer, batch=(), scale=1.0) -> torch.Tensor:
    return torch.from_numpy(scale * rng.normal(size=(*batch, sw.action_dim))).to(sw.dtype)


def rotation(phi: float, dtype=torch.float64) -> torch.Tensor:
    c, s = np.cos(phi), np.sin(phi)
    return torch.tensor([[c, -s], [s, c]], dtype=dtype)


def rigid_motion_state(sw: Swimmer, x: torch.Tensor, phi: float, shift) -> torch.Tensor:
    """Rotate the whole swimmer by ``phi`` about the origin, then translate it by ``shift``."""
    R = rotation(phi, x.dtype)
    shift = torch.as_tensor(shift, dtype=x.dtype)
    pos = x[..., sw.POS] @ R.T + shift
    ang = x[..., sw.ANG] + phi
    vel = x[..., sw.VEL] @ R.T
    return torch.cat((pos, ang, vel, x[..., sw.ANGVEL]), -1)
