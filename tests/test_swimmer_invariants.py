"""Physical invariants of the swimmer for every d in 3..10, both backends, both dtypes.

Ground truths (STYLE §11, §13; docs/design.md §2): rest stays at rest; kinetic energy never rises
without torque (``dE/dt = 2D ≤ 0``); the power balance ``dE/dt = Σ_j τ_j (θ̇_j − θ̇_{j+1}) + 2D``
(the joint-power sign implied by the generalized torques ``τ_i − τ_{i−1}``, see the README);
equivariance under rigid motions; linear and angular momentum balance with the drag forces
recomputed from the formula of docs/design.md §2; determinism and finiteness; batch shapes and
broadcasting;
the numba kernels against the eager torch code, and ``step_jacobians`` against
``torch.func.jacfwd`` and central differences.
"""

from __future__ import annotations

import zlib

import numba
import numpy as np
import pytest
import torch
from swimmer_random import (
    BACKENDS,
    DTYPES,
    LINKS,
    eps,
    random_action,
    random_params,
    random_state,
    random_swimmer,
    rigid_motion_state,
    rotation,
)

from rhddp import Swimmer

LINKS_ALL = pytest.mark.parametrize("d", LINKS)
BACKEND = pytest.mark.parametrize("backend", BACKENDS)
# float32 first: in a fresh clone this file's worker then compiles the float32 kernels while
# the worker that starts with test_coordinates.py compiles the float64 ones, instead of waiting
# for them (tests/numba_compile_lock.py).
DTYPE = pytest.mark.parametrize("dtype", DTYPES[::-1], ids=["f32", "f64"])


def rtol(dtype: torch.dtype) -> float:
    """Relative tolerance of one evaluation of ``f``: ~1e-10 in float64, ~1e-4 in float32."""
    return 1e-10 if dtype == torch.float64 else 1e3 * eps(torch.float32)


def assert_close(a, b, dtype, what: str, scale=None):
    scale = max(1.0, float(b.abs().max())) if scale is None else scale
    err = float((a - b).abs().max()) / scale
    assert err <= rtol(dtype), f"{what}: relative max error {err:.2e} > {rtol(dtype):.0e}"


def seed_of(*parts) -> int:
    """A reproducible seed per test case (not Python's salted ``hash``)."""
    return zlib.crc32("/".join(map(str, parts)).encode())


def centre_velocities(sw: Swimmer, x: torch.Tensor) -> torch.Tensor:
    """``ẋ_i`` by differentiating the link centres along ``q̇`` (not ``link_velocities``)."""
    qdot = torch.cat((x[..., sw.VEL], x[..., sw.ANGVEL], torch.zeros_like(x[..., sw.VEL]),
                      torch.zeros_like(x[..., sw.ANGVEL])), -1)
    return torch.func.jvp(sw.link_centres, (x,), (qdot,))[1]


def drag_forces(sw: Swimmer, x: torch.Tensor):
    """docs/design.md §2: ``F_i = −kn l_i (ẋ_i·n̂_i) n̂_i − kt l_i (ẋ_i·t̂_i) t̂_i``,
    ``T_i = −kn l_i³ θ̇_i / 12``."""
    v = centre_velocities(sw, x)
    th, w = x[..., sw.ANG], x[..., sw.ANGVEL]
    t_hat = torch.stack((torch.cos(th), torch.sin(th)), -1)
    n_hat = torch.stack((torch.sin(th), -torch.cos(th)), -1)
    ll = sw.link_length
    vn = (v * n_hat).sum(-1, keepdim=True)
    vt = (v * t_hat).sum(-1, keepdim=True)
    F = -sw.kn * ll[:, None] * vn * n_hat - sw.kt * ll[:, None] * vt * t_hat
    T = -sw.kn * ll**3 * w / 12.0
    return F, T, v


def dE_dt(sw: Swimmer, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Rate of change of the kinetic energy along the flow, by forward-mode autodiff."""
    return torch.func.jvp(sw.kinetic_energy, (x,), (sw.dynamics(x, u),))[1]


# ---------------------------------------------------------------------------- energy & rest
@LINKS_ALL
@BACKEND
@DTYPE
def test_rest_stays_at_rest(d, backend, dtype):
    rng = np.random.default_rng(seed_of("rest", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (16,))  # any pose and shape, bent included
    x[..., sw.VEL] = 0.0
    x[..., sw.ANGVEL] = 0.0
    u = torch.zeros(16, sw.action_dim, dtype=dtype)
    f = sw.dynamics(x, u)
    assert bool((f == 0).all()), f"xdot at rest: max |f| = {float(f.abs().max()):.2e}"
    x1 = x
    for _ in range(5):
        x1 = sw.step(x1, u)
    assert bool((x1 == x).all()), f"moved from rest by {float((x1 - x).abs().max()):.2e}"


@LINKS_ALL
@BACKEND
@DTYPE
def test_kinetic_energy_never_rises_without_torque(d, backend, dtype):
    rng = np.random.default_rng(seed_of("energy", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (8,))
    u = torch.zeros(8, sw.action_dim, dtype=dtype)
    energies = [sw.kinetic_energy(x)]
    for _ in range(20):
        x = sw.step(x, u)
        energies.append(sw.kinetic_energy(x))
    E = torch.stack(energies).double()
    slack = 10 * eps(dtype) * E[0]
    rises = (E[1:] - E[:-1]).max()
    assert torch.all(E[1:] <= E[:-1] + slack), f"energy rose by {float(rises):.2e}"
    assert torch.all(E[-1] < 0.9 * E[0])  # and the fluid really dissipates it
    assert torch.all(E >= 0)


@LINKS_ALL
@BACKEND
@DTYPE
def test_energy_rate_without_torque_is_drag_power(d, backend, dtype):
    rng = np.random.default_rng(seed_of("drag_power", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (32,))
    u = torch.zeros(32, sw.action_dim, dtype=dtype)
    P = sw.drag_power(x)
    assert torch.all(P <= 0)
    assert_close(dE_dt(sw, x, u), P, dtype, "dE/dt vs drag power")
    # drag power = Σ F_i·ẋ_i + T_i θ̇_i, with the forces of docs/design.md §2
    F, T, v = drag_forces(sw, x)
    P_ref = (F * v).sum((-1, -2)) + (T * x[..., sw.ANGVEL]).sum(-1)
    assert_close(P, P_ref, dtype, "drag_power vs docs/design.md §2's forces")


@LINKS_ALL
@BACKEND
@DTYPE
def test_power_balance(d, backend, dtype):
    rng = np.random.default_rng(seed_of("power", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (32,))
    u = random_action(rng, sw, (32,), scale=3.0)
    lhs = dE_dt(sw, x, u)
    rhs = sw.joint_power(x, u) + sw.drag_power(x)
    scale = max(1.0, float(lhs.abs().max()))
    assert_close(lhs, rhs, dtype, "dE/dt vs joint power + drag power", scale)
    # joint power written out: Σ_i (τ_i − τ_{i−1}) θ̇_i, τ_0 = τ_d = 0
    tau = torch.nn.functional.pad(u, (1, 1))
    gen = tau[..., 1:] - tau[..., :-1]
    assert_close(sw.joint_power(x, u), (gen * x[..., sw.ANGVEL]).sum(-1), dtype, "joint power")


# ---------------------------------------------------------------------------- symmetries
@LINKS_ALL
@BACKEND
@DTYPE
def test_qdd_equivariant_under_rigid_motion(d, backend, dtype):
    rng = np.random.default_rng(seed_of("rigid", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (16,))
    u = random_action(rng, sw, (16,))
    f = sw.dynamics(x, u)
    for _ in range(3):
        phi = float(rng.uniform(-np.pi, np.pi))
        shift = rng.normal(0.0, 5.0, 2)
        f2 = sw.dynamics(rigid_motion_state(sw, x, phi, shift), u)
        R = rotation(phi, dtype)
        assert_close(f2[..., sw.VEL], f[..., sw.VEL] @ R.T, dtype, "rotated CoM acceleration",
                     max(1.0, float(f.abs().max())))
        assert_close(f2[..., sw.ANGVEL], f[..., sw.ANGVEL], dtype, "angular accelerations",
                     max(1.0, float(f.abs().max())))
        # and q̇ rotates the same way
        assert_close(f2[..., sw.POS], f[..., sw.POS] @ R.T, dtype, "CoM velocity")
        assert_close(f2[..., sw.ANG], f[..., sw.ANG], dtype, "angular velocities")


@LINKS_ALL
@BACKEND
@DTYPE
def test_linear_momentum_balance(d, backend, dtype):
    """Σ_i F_i (drag, recomputed from docs/design.md §2) = M c̈; joint forces and torques are
    internal."""
    rng = np.random.default_rng(seed_of("momentum", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (32,))
    u = random_action(rng, sw, (32,), scale=3.0)
    F, _, _ = drag_forces(sw, x)
    acc = sw.dynamics(x, u)[..., sw.VEL]
    assert_close(sw.total_mass * acc, F.sum(-2), dtype, "M c̈ vs Σ F_i")


@LINKS_ALL
@BACKEND
@DTYPE
def test_angular_momentum_balance(d, backend, dtype):
    """d/dt Σ [m_i x_i × ẋ_i + I_i θ̇_i] = Σ [x_i × F_i + T_i]: the joint torques cancel."""
    rng = np.random.default_rng(seed_of("angmom", d, backend))
    sw = random_swimmer(rng, d, backend, dtype)
    x = random_state(rng, sw, (32,))
    u = random_action(rng, sw, (32,), scale=3.0)

    def H(xx):
        c, v = sw.link_centres(xx), sw.link_velocities(xx)
        cross = c[..., 0] * v[..., 1] - c[..., 1] * v[..., 0]
        return (sw.link_mass * cross).sum(-1) + (sw.inertia * xx[..., sw.ANGVEL]).sum(-1)

    dH = torch.func.jvp(H, (x,), (sw.dynamics(x, u),))[1]
    F, T, _ = drag_forces(sw, x)
    c = sw.link_centres(x)
    moment = (c[..., 0] * F[..., 1] - c[..., 1] * F[..., 0]).sum(-1) + T.sum(-1)
    assert_close(dH, moment, dtype, "dH/dt vs external moment")


@LINKS_ALL
@DTYPE
def test_link_velocities_are_centre_derivatives(d, dtype):
    rng = np.random.default_rng(seed_of("linkvel", d))
    sw = random_swimmer(rng, d, "auto", dtype)
    x = random_state(rng, sw, (8,))
    assert_close(sw.link_velocities(x), centre_velocities(sw, x), dtype, "link velocities")


# ---------------------------------------------------------------------------- robustness
@LINKS_ALL
@BACKEND
@DTYPE
def test_finite_and_deterministic(d, backend, dtype):
    def run(seed):
        rng = np.random.default_rng(seed)
        sw = random_swimmer(rng, d, backend, dtype)
        # moderate speeds: at |θ̇| of tens of rad/s explicit RK4 with dt = 0.05 leaves its
        # stability region for short, light links (the continuous flow stays bounded)
        x = random_state(rng, sw, (64,))
        xs = [x]
        for _ in range(10):
            xs.append(sw.step(xs[-1], random_action(rng, sw, (64,))))
        return torch.stack(xs), sw.dynamics(xs[-1], random_action(rng, sw, (64,)))

    seed = seed_of("finite", d, backend)
    traj, f = run(seed)
    assert traj.dtype == dtype and f.dtype == dtype
    assert torch.isfinite(traj).all() and torch.isfinite(f).all()
    traj2, f2 = run(seed)
    assert torch.equal(traj, traj2) and torch.equal(f, f2)


SHAPES = [  # (batch of x, batch of u) -> broadcast batch
    ((), ()),
    ((5,), (5,)),
    ((2, 3), (2, 3)),
    ((4, 1), (3,)),
    ((), (6,)),
    ((2, 1, 3), (1, 4, 1)),
]


@LINKS_ALL
@BACKEND
@pytest.mark.parametrize("shapes", SHAPES, ids=str)
def test_batch_shapes_and_broadcasting(d, backend, shapes):
    bx, bu = shapes
    rng = np.random.default_rng(seed_of("shapes", d, backend, shapes))
    sw = random_swimmer(rng, d, backend)
    x = random_state(rng, sw, bx)
    u = random_action(rng, sw, bu)
    batch = torch.broadcast_shapes(bx, bu)
    n, m = sw.state_dim, sw.action_dim
    xe = x.expand(*batch, n).reshape(-1, n)
    ue = u.expand(*batch, m).reshape(-1, m)
    for name in ("dynamics", "step"):
        out = getattr(sw, name)(x, u)
        assert out.shape == (*batch, n), name
        # same values as one flat batch, and as one sample at a time
        flat = getattr(sw, name)(xe, ue)
        assert_close(out.reshape(-1, n), flat, torch.float64, f"{name}: shaped vs flat")
        for b in (0, xe.shape[0] - 1):
            one = getattr(sw, name)(xe[b], ue[b])
            assert_close(flat[b], one, torch.float64, f"{name}: batched vs single")
    if backend == "auto":  # the torch fallback's shapes: test_step_jacobians_batch_shapes
        _check_jacobian_shapes(sw, x, u, batch)


def _check_jacobian_shapes(sw, x, u, batch):
    n, m = sw.state_dim, sw.action_dim
    xn, F_x, F_u = sw.step_jacobians(x, u)
    assert xn.shape == (*batch, n) and F_x.shape == (*batch, n, n) and F_u.shape == (*batch, n, m)
    assert xn.dtype == F_x.dtype == F_u.dtype == torch.float64
    assert_close(xn, sw.step(x, u), torch.float64, "step_jacobians' x_next vs step")


@pytest.mark.parametrize("shapes", SHAPES, ids=str)
def test_step_jacobians_batch_shapes_torch_backend(shapes):
    bx, bu = shapes
    rng = np.random.default_rng(seed_of("jac_shapes", shapes))
    sw = random_swimmer(rng, 4, "torch")
    _check_jacobian_shapes(sw, random_state(rng, sw, bx), random_action(rng, sw, bu),
                           torch.broadcast_shapes(bx, bu))


@LINKS_ALL
def test_threaded_kernel_matches_single_samples(d):
    """Batches above the kernel's threading threshold (256) give the per-sample results."""
    rng = np.random.default_rng(seed_of("threads", d))
    sw = random_swimmer(rng, d)
    x = random_state(rng, sw, (700,))
    u = random_action(rng, sw, (700,))
    for name in ("dynamics", "step"):
        out = getattr(sw, name)(x, u)
        for b in (0, 255, 256, 699):
            assert torch.equal(out[b], getattr(sw, name)(x[b], u[b])), (name, b)
    xn, F_x, _ = sw.step_jacobians(x, u)
    for b in (0, 699):
        assert torch.equal(F_x[b], sw.step_jacobians(x[b], u[b])[1]), b
    # and the number of threads does not change any result
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = sw.step(x, u), sw.step_jacobians(x, u)[1]
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = sw.step(x, u), sw.step_jacobians(x, u)[1]
    finally:
        numba.set_num_threads(before)
    assert torch.equal(one[0], many[0]) and torch.equal(one[1], many[1])


@LINKS_ALL
@BACKEND
def test_non_contiguous_inputs(d, backend):
    rng = np.random.default_rng(seed_of("strides", d, backend))
    sw = random_swimmer(rng, d, backend)
    x = random_state(rng, sw, (9,))
    u = random_action(rng, sw, (9,))
    xt, ut = x.T.contiguous().T, u.T.contiguous().T  # same values, column-major
    assert not xt.is_contiguous()
    big = torch.zeros(9, 2 * sw.state_dim, dtype=torch.float64)
    big[:, ::2] = x
    # the kernel copies to contiguous rows: bitwise equal; torch's matmuls may round apart
    same = torch.equal if backend == "auto" else (
        lambda a, b: float((a - b).abs().max()) <= 1e-14 * max(1.0, float(b.abs().max())))
    for name in ("dynamics", "step"):
        ref = getattr(sw, name)(x, u)
        assert same(getattr(sw, name)(xt, ut), ref), name
        assert same(getattr(sw, name)(big[:, ::2], u), ref), name


@pytest.mark.parametrize("d", [3, 10])
@BACKEND
def test_empty_batch(d, backend):
    sw = Swimmer(d, backend=backend)
    x = torch.zeros(0, sw.state_dim, dtype=torch.float64)
    u = torch.zeros(0, sw.action_dim, dtype=torch.float64)
    assert sw.dynamics(x, u).shape == (0, sw.state_dim)
    assert sw.step(x, u).shape == (0, sw.state_dim)
    xn, F_x, F_u = sw.step_jacobians(x, u)
    assert xn.shape == (0, sw.state_dim) and F_x.shape == (0, sw.state_dim, sw.state_dim)
    assert F_u.shape == (0, sw.state_dim, sw.action_dim)


# ---------------------------------------------------------------------------- backends
def _pair(d, dtype, tag):
    rng = np.random.default_rng(seed_of(tag, d, dtype))
    params = random_params(rng, d)
    fast = Swimmer(d, **params, dtype=dtype)  # "auto": numba for plain CPU tensors
    slow = Swimmer(d, **params, dtype=dtype, backend="torch")
    x = random_state(rng, fast, (40,), vel_scale=2.0)
    u = random_action(rng, fast, (40,), scale=3.0)
    return fast, slow, x, u


@LINKS_ALL
def test_auto_backend_uses_the_kernel_for_plain_tensors(d):
    fast, slow, x, u = _pair(d, torch.float64, "dispatch")
    assert fast.kernel is not None and fast.uses_kernel(x, u)
    assert slow.kernel is None
    assert not fast.uses_kernel(x.clone().requires_grad_(), u)


@LINKS_ALL
@DTYPE
def test_numba_matches_torch(d, dtype):
    fast, slow, x, u = _pair(d, dtype, "backends")
    tol = 1e-12 if dtype == torch.float64 else 1e3 * eps(torch.float32)
    for name in ("dynamics", "step"):
        a, b = getattr(fast, name)(x, u), getattr(slow, name)(x, u)
        assert a.dtype == b.dtype == dtype
        err = float((a - b).abs().max()) / max(1.0, float(b.abs().max()))
        assert err <= tol, f"{name}: numba vs torch relative error {err:.2e}"
    # a short trajectory stays together too
    xa, xb = x, x
    for _ in range(10):
        xa, xb = fast.step(xa, u), slow.step(xb, u)
    err = float((xa - xb).abs().max()) / max(1.0, float(xb.abs().max()))
    assert err <= 10 * tol, f"10 steps: numba vs torch relative error {err:.2e}"


def _jacfwd_step(sw_torch: Swimmer, x, u):
    n = sw_torch.state_dim

    def one(xu):
        return sw_torch.step(xu[None, :n], xu[None, n:], check=False)[0]

    J = torch.func.vmap(torch.func.jacfwd(one))(torch.cat((x, u), -1))
    return J[..., :n], J[..., n:]


@LINKS_ALL
def test_step_jacobians_match_jacfwd(d):
    fast, slow, x, u = _pair(d, torch.float64, "jac")
    x, u = x[:8], u[:8]
    J_x, J_u = _jacfwd_step(slow, x, u)
    scale = max(1.0, float(J_x.abs().max()), float(J_u.abs().max()))
    for sw in (fast, slow):  # complex step (numba) and the torch fallback
        xn, F_x, F_u = sw.step_jacobians(x, u)
        assert_close(xn, slow.step(x, u), torch.float64, "step_jacobians' step")
        err = max(float((F_x - J_x).abs().max()), float((F_u - J_u).abs().max())) / scale
        assert err <= 1e-12, f"{sw.backend}: step_jacobians vs jacfwd, relative error {err:.2e}"


@LINKS_ALL
def test_step_jacobians_match_central_differences(d):
    fast, _, x, u = _pair(d, torch.float64, "fd")
    x, u = x[:4], u[:4]
    _, F_x, F_u = fast.step_jacobians(x, u)
    h = 1e-6
    n, m = fast.state_dim, fast.action_dim
    fd_x = torch.stack([
        (fast.step(x + h * e, u) - fast.step(x - h * e, u)) / (2 * h)
        for e in torch.eye(n, dtype=torch.float64)
    ], -1)
    fd_u = torch.stack([
        (fast.step(x, u + h * e) - fast.step(x, u - h * e)) / (2 * h)
        for e in torch.eye(m, dtype=torch.float64)
    ], -1)
    scale = max(1.0, float(F_x.abs().max()))
    err = max(float((F_x - fd_x).abs().max()), float((F_u - fd_u).abs().max())) / scale
    assert err < 1e-7, f"step_jacobians vs central differences: relative residual {err:.2e}"


@LINKS_ALL
def test_float32_step_jacobians_are_float64_of_the_same_model(d):
    rng = np.random.default_rng(seed_of("jac32", d))
    params = random_params(rng, d)
    sw32 = Swimmer(d, **params, dtype=torch.float32)
    sw64 = Swimmer(d, **params, dtype=torch.float64)
    x = random_state(rng, sw64, (4,))
    u = random_action(rng, sw64, (4,))
    xn32, F_x32, F_u32 = sw32.step_jacobians(x.float(), u.float())
    xn64, F_x64, F_u64 = sw64.step_jacobians(x.float().double(), u.float().double())
    assert F_x32.dtype == torch.float64
    for a, b in ((xn32, xn64), (F_x32, F_x64), (F_u32, F_u64)):
        assert_close(a, b, torch.float32, "float32 swimmer's float64 Jacobians")
