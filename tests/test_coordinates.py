"""Internal coordinates, the reward and the geometry (docs/design.md §2–3, issue 2).

Ground truths: the round trips are exact (to rounding); ``to_internal`` is invariant under any
rigid motion of swimmer + target; the reward is the same number in both coordinate systems;
the target's coordinates in the nose-link frame are those of a point built from that frame;
the chain points are one link length apart along each link's axis, and the mass-weighted
mean of the centres is the CoM of the state.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from swimmer_random import DTYPES, LINKS, eps, random_action, random_state, random_swimmer

from rhddp import (
    Swimmer,
    from_internal,
    internal_dim,
    internal_reward,
    internal_slices,
    swimmer_reward,
    to_internal,
)
from rhddp.swimmer.reward import reward_from_offset, target_reward

# The paper's reward weights (eq. 8 with the public ports' cx, cu), written here, not imported:
# a changed default in the code must fail these tests.
CX, CU = 2.0, 0.04

DTYPE = pytest.mark.parametrize("dtype", DTYPES, ids=["f64", "f32"])


def tol(dtype) -> float:
    return 1e-12 if dtype == torch.float64 else 1e2 * eps(torch.float32)


def _case(d, dtype, seed, batch=(16,)):
    rng = np.random.default_rng(seed)
    sw = random_swimmer(rng, d, dtype=dtype)
    x = random_state(rng, sw, batch)
    target = torch.from_numpy(rng.normal(0.0, 5.0, (*batch, 2))).to(dtype)
    return rng, sw, x, target


def _pose(sw, x):
    """The pose ``(nose, θ_1)`` of a state: what from_internal needs to put it back."""
    return torch.cat((sw.nose(x), x[..., 2:3]), -1)


def _close(a, b, dtype, what):
    err = float((a - b).abs().max()) / max(1.0, float(b.abs().max()))
    assert err <= tol(dtype), f"{what}: relative error {err:.2e}"


@pytest.mark.parametrize("d", LINKS)
def test_internal_dim(d):
    rng, sw, x, target = _case(d, torch.float64, d)
    z = to_internal(sw, x, target)
    assert internal_dim(d) == 2 * d + 3 == sw.state_dim - 1
    assert z.shape == (16, 2 * d + 3)
    sl = internal_slices(d)
    sizes = [sl[k].stop - sl[k].start for k in ("TARGET", "REL_ANG", "VEL", "ANGVEL")]
    assert sizes == [2, d - 1, 2, d] and sl["ANGVEL"].stop == internal_dim(d)


@pytest.mark.parametrize("d", LINKS)
@DTYPE
def test_round_trip_absolute_internal_absolute(d, dtype):
    _, sw, x, target = _case(d, dtype, 100 + d)
    z = to_internal(sw, x, target)
    x2, target2 = from_internal(sw, z, _pose(sw, x))
    _close(x2, x, dtype, "from_internal(to_internal(x), true pose) vs x")
    _close(target2, target, dtype, "target round trip")


@pytest.mark.parametrize("d", LINKS)
@DTYPE
def test_round_trip_internal_absolute_internal(d, dtype):
    rng, sw, x, target = _case(d, dtype, 200 + d)
    z = to_internal(sw, x, target)
    for pose in (None, torch.from_numpy(rng.normal(0.0, 3.0, (16, 3))).to(dtype)):
        x2, target2 = from_internal(sw, z, pose)
        _close(to_internal(sw, x2, target2), z, dtype, "to_internal(from_internal(z))")
    # the default pose: nose at the origin, θ_1 = 0
    x0, _ = from_internal(sw, z)
    _close(sw.nose(x0), torch.zeros(16, 2, dtype=dtype), dtype, "default pose nose")
    assert bool((x0[..., 2] == 0).all())


@pytest.mark.parametrize("d", LINKS)
@DTYPE
def test_to_internal_invariant_under_rigid_motion(d, dtype):
    rng, sw, x, target = _case(d, dtype, 300 + d)
    z = to_internal(sw, x, target)
    for _ in range(3):
        phi = float(rng.uniform(-np.pi, np.pi)) + 2 * np.pi * int(rng.integers(-2, 3))
        shift = torch.from_numpy(rng.normal(0.0, 10.0, 2)).to(dtype)
        c, s = np.cos(phi), np.sin(phi)
        R = torch.tensor([[c, -s], [s, c]], dtype=dtype)
        x2 = torch.cat((x[..., :2] @ R.T + shift, x[..., sw.ANG] + phi, x[..., sw.VEL] @ R.T,
                        x[..., sw.ANGVEL]), -1)
        z2 = to_internal(sw, x2, target @ R.T + shift)
        scale = 1e2 if dtype == torch.float32 else 1.0  # |shift| ~ 10 costs float32 digits
        err = float((z2 - z).abs().max()) / max(1.0, float(z.abs().max()))
        assert err <= scale * tol(dtype), f"rigid motion changed z by {err:.2e}"


@pytest.mark.parametrize("d", LINKS)
@DTYPE
def test_reward_equal_in_both_coordinate_systems(d, dtype):
    rng, sw, x, target = _case(d, dtype, 400 + d)
    u = random_action(rng, sw, (16,))
    z = to_internal(sw, x, target)
    r_abs = swimmer_reward(sw, x, u, target)
    r_int = internal_reward(z, u)
    assert r_abs.shape == (16,)
    _close(r_int, r_abs, dtype, "internal vs absolute reward")
    # eq. (8) written out
    p2 = ((target - sw.nose(x)) ** 2).sum(-1)
    _close(r_abs, -CX * p2 / torch.sqrt(p2 + 1) - CU * (u**2).sum(-1), dtype, "eq. (8)")
    # and the same with other weights
    _close(internal_reward(z, u, cx=0.5, cu=1.5), swimmer_reward(sw, x, u, target, 0.5, 1.5),
           dtype, "reward weights")


def test_reward_shape_linear_far_quadratic_near():
    """Eq. (8): ≈ −cx |p| far away, ≈ −cx |p|² near the target, maximal (0) on it."""
    far = torch.tensor([[3e3, 4e3]], dtype=torch.float64)
    near = torch.tensor([[3e-4, 4e-4]], dtype=torch.float64)
    # |p|²/sqrt(|p|²+1) = |p| − 1/(2|p|) + O(|p|⁻³)
    torch.testing.assert_close(target_reward(far), torch.tensor([-CX * (5e3 - 1e-4)],
                               dtype=torch.float64), rtol=1e-14, atol=0)
    torch.testing.assert_close(target_reward(near), torch.tensor([-CX * 25e-8],
                               dtype=torch.float64), rtol=1e-6, atol=0)
    zero = torch.zeros(1, 2, dtype=torch.float64, requires_grad=True)
    r = reward_from_offset(zero, torch.zeros(1, 3, dtype=torch.float64))
    assert float(r.detach()) == 0.0
    (g,) = torch.autograd.grad(r.sum(), zero)
    assert bool((g == 0).all())


@pytest.mark.parametrize("d", [3, 7])
def test_target_expressed_in_the_nose_link_frame(d):
    """target = nose + a t̂_1 + b n̂_1  ⇒  z[:2] = (a, b); velocity likewise."""
    rng, sw, x, _ = _case(d, torch.float64, 500 + d)
    th1 = x[..., 2]
    t1 = torch.stack((torch.cos(th1), torch.sin(th1)), -1)
    n1 = torch.stack((torch.sin(th1), -torch.cos(th1)), -1)
    ab = torch.from_numpy(rng.normal(size=(16, 2)))
    target = sw.nose(x) + ab[..., :1] * t1 + ab[..., 1:] * n1
    z = to_internal(sw, x, target)
    sl = internal_slices(d)
    _close(z[..., sl["TARGET"]], ab, torch.float64, "target in the link frame")
    v = x[..., sw.VEL]
    v_local = torch.stack(((v * t1).sum(-1), (v * n1).sum(-1)), -1)
    _close(z[..., sl["VEL"]], v_local, torch.float64, "CoM velocity in the link frame")
    th = x[..., sw.ANG]
    _close(z[..., sl["REL_ANG"]], th[..., 1:] - th[..., :-1], torch.float64, "relative angles")
    assert torch.equal(z[..., sl["ANGVEL"]], x[..., sw.ANGVEL])


def test_internal_coordinates_broadcast_a_single_target():
    rng, sw, x, _ = _case(4, torch.float64, 600, batch=(3, 5))
    target = torch.tensor([1.0, -2.0], dtype=torch.float64)
    z = to_internal(sw, x, target)
    assert z.shape == (3, 5, internal_dim(4))
    _close(z, to_internal(sw, x, target.expand(3, 5, 2)), torch.float64, "broadcast target")
    x2, t2 = from_internal(sw, z, torch.zeros(3, dtype=torch.float64))
    assert x2.shape == x.shape and t2.shape == (3, 5, 2)


# ---------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("d", LINKS)
@DTYPE
def test_geometry(d, dtype):
    _, sw, x, _ = _case(d, dtype, 700 + d)
    centres, joints, nose = sw.link_centres(x), sw.joints(x), sw.nose(x)
    assert centres.shape == (16, d, 2) and joints.shape == (16, d + 1, 2) and nose.shape == (16, 2)
    th = x[..., sw.ANG]
    t_hat = torch.stack((torch.cos(th), torch.sin(th)), -1)
    ll = sw.link_length
    seg = joints[..., 1:, :] - joints[..., :-1, :]
    # consecutive chain points are one link length apart, along the link's axis t̂_i
    _close(seg.norm(dim=-1), ll.expand(16, d), dtype, "joint distances vs link lengths")
    _close(seg, ll[:, None] * t_hat, dtype, "segment i = l_i t̂_i")
    # each centre is the midpoint of its link
    _close(centres, 0.5 * (joints[..., 1:, :] + joints[..., :-1, :]), dtype, "centres")
    # the nose is the free end of link 1: the first chain point
    _close(nose, joints[..., 0, :], dtype, "nose vs joints[0]")
    _close(nose, centres[..., 0, :] - 0.5 * ll[0] * t_hat[..., 0, :], dtype, "nose formula")
    # the mass-weighted mean of the centres is the CoM of the state
    cm = (sw.link_mass[:, None] * centres).sum(-2) / sw.link_mass.sum()
    _close(cm, x[..., sw.POS], dtype, "centre of mass")


@pytest.mark.parametrize("d", [3, 6])
def test_straight_state(d):
    sw = random_swimmer(np.random.default_rng(800 + d), d)
    x = sw.straight_state(position=(1.0, 2.0), heading=0.3, batch_shape=(4,))
    assert x.shape == (4, sw.state_dim)
    j = sw.joints(x)
    direction = torch.tensor([np.cos(0.3), np.sin(0.3)], dtype=torch.float64)
    # a straight chain: every segment along t̂, the nose at the −t̂ end
    seg = j[..., 1:, :] - j[..., :-1, :]
    _close(seg, sw.link_length[:, None] * direction, torch.float64, "straight segments")
    assert bool((sw.kinetic_energy(x) == 0).all())


# ---------------------------------------------------------------------------- internal step
@pytest.mark.parametrize("backend", ["auto", "torch"])
@pytest.mark.parametrize("d", [3, 6, 10])
def test_step_internal_is_the_absolute_step_seen_internally(d, backend):
    """``step_internal(z)`` = ``to_internal(step(x), target)`` for ``x, target`` placed from
    ``z`` at *any* pose (equivariance makes it well defined)."""
    rng, sw, x, target = _case(d, torch.float64, 900 + d)
    sw = Swimmer(d, link_length=sw.link_length, link_mass=sw.link_mass, kn=sw.kn, kt=sw.kt,
                 backend=backend)
    u = random_action(rng, sw, (16,))
    z = to_internal(sw, x, target)
    x2, t2 = from_internal(sw, z, torch.from_numpy(rng.normal(0.0, 3.0, (16, 3))))
    expected = to_internal(sw, sw.step(x2, u), t2)
    _close(sw.step_internal(z, u), expected, torch.float64, "step_internal, random pose")
    _close(sw.step_internal(z, u), to_internal(sw, sw.step(x, u), target), torch.float64,
           "step_internal, the true pose")
    assert sw.step_internal(z[0], u[0]).shape == (internal_dim(d),)


@pytest.mark.parametrize("d", [3, 10])
def test_step_internal_jacobians_match_jacfwd(d):
    rng = np.random.default_rng(950 + d)
    params = {"link_length": rng.uniform(0.5, 1.5, d).tolist(), "kn": 6.0, "kt": 0.4}
    fast, slow = Swimmer(d, **params), Swimmer(d, **params, backend="torch")
    x = random_state(rng, fast, (4,))
    target = torch.from_numpy(rng.normal(0.0, 3.0, (4, 2)))
    z, u = to_internal(fast, x, target), random_action(rng, fast, (4,))
    nz = internal_dim(d)

    def one(zu):
        return slow.step_internal(zu[None, :nz], zu[None, nz:], check=False)[0]

    J = torch.func.vmap(torch.func.jacfwd(one))(torch.cat((z, u), -1))
    for sw in (fast, slow):
        zn, F_z, F_u = sw.step_internal_jacobians(z, u)
        _close(zn, slow.step_internal(z, u), torch.float64, f"{sw.backend}: z_next")
        _close(F_z, J[..., :nz], torch.float64, f"{sw.backend}: F_z")
        _close(F_u, J[..., nz:], torch.float64, f"{sw.backend}: F_u")
