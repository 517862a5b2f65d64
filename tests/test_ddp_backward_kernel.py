"""The compiled collocation backward sweep against the torch sweep (the reference): same
gains, value models, expected improvement and factorization failures."""

from __future__ import annotations

import pytest
import torch

from rhddp.ddp.backward import backward_sweep
from rhddp.ddp.forward import rollout
from rhddp.ddp.qmodel import CollocationCloud, CollocationModel, final_value
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import to_internal
from rhddp.swimmer.task import SwimmerTask
from rhddp.swimmer.tasks import sample_tasks


def _model(d: int, B: int, pattern: str, dtype=torch.float64):
    sw = Swimmer(d, dtype=dtype)
    task = SwimmerTask(sw, coordinates="internal")
    x, tg = sample_tasks(sw, B, seed=d)
    z = to_internal(sw, x, tg)
    g = torch.Generator().manual_seed(B)
    U = (0.3 * torch.randn(B, 12, sw.action_dim, generator=g, dtype=torch.float64)).to(dtype)
    X, _, _ = rollout(task, z, U)
    cloud = CollocationCloud(z.shape[-1], sw.action_dim, scale=1e-2 if dtype == torch.float32
                             else 1e-3, pattern=pattern, dtype=dtype)
    return CollocationModel(task, X, U, cloud), final_value(task, X[:, -1]), z.shape[-1]


@pytest.mark.parametrize("d,B,pattern", [(3, 1, "minimal"), (5, 4, "minimal"),
                                         (10, 2, "minimal"), (3, 3, "symmetric")])
@pytest.mark.parametrize("mu", [3.0, 100.0])  # random controls: Q_uu needs damping
def test_fused_sweep_equals_the_torch_sweep(d, B, pattern, mu):
    model, Vt_N, n = _model(d, B, pattern)
    assert (model.cloud.gather is not None) == (pattern == "minimal")
    mu_t = torch.full((B,), mu, dtype=torch.float64)
    assert model.fused_sweep(Vt_N, mu_t) is not None  # the compiled path is the one compared
    ref = backward_sweep(model, Vt_N, mu_t, n, fused=False)
    out = backward_sweep(model, Vt_N, mu_t, n)
    assert bool(ref.ok.any())
    assert torch.equal(out.ok, ref.ok)
    ok = ref.ok
    for name in ("k", "K", "Vt", "dV1", "dV2"):
        a, b = getattr(out, name)[ok], getattr(ref, name)[ok]
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10 * float(b.abs().max()),
                                   msg=name)


def test_fused_sweep_float32():
    """float32 model data: the fused sweep (float64 accumulation) is at least as close as the
    torch float32 sweep to the float64 sweep of the same data."""
    import copy

    model, Vt_N, n = _model(4, 3, "minimal", torch.float32)
    mu = torch.full((3,), 100.0, dtype=torch.float32)
    ref = backward_sweep(model, Vt_N, mu, n, fused=False)
    out = backward_sweep(model, Vt_N, mu, n)
    exact_model = copy.copy(model)
    for name in ("r", "dr", "dY"):
        setattr(exact_model, name, getattr(model, name).double())
    exact_model.cloud = CollocationCloud(n, 3, scale=1e-2, pattern="minimal",
                                         dtype=torch.float64)
    exact = backward_sweep(exact_model, Vt_N.double(), mu.double(), n, fused=False)
    assert out.K.dtype == torch.float32 and torch.equal(out.ok, ref.ok) and bool(ref.ok.all())
    err_fused = float((out.K.double() - exact.K).abs().max())
    err_torch = float((ref.K.double() - exact.K).abs().max())
    assert err_fused <= max(err_torch, 1e-6 * float(exact.K.abs().max()))


def test_fused_sweep_reports_failed_factorizations_like_the_torch_sweep():
    """A negative mu makes mu I - Q_uu indefinite for some problems only."""
    model, Vt_N, n = _model(3, 4, "minimal")
    mu = torch.tensor([100.0, -1e6, 100.0, -1e6], dtype=torch.float64)
    ref = backward_sweep(model, Vt_N, mu, n, fused=False)
    out = backward_sweep(model, Vt_N, mu, n)
    assert ref.ok.tolist() == [True, False, True, False]
    assert torch.equal(out.ok, ref.ok)


def test_fused_sweep_is_not_used_off_cpu_floats_or_under_autograd():
    model, Vt_N, n = _model(3, 2, "minimal")
    mu = torch.zeros(2, dtype=torch.float64)
    assert model.fused_sweep(Vt_N.requires_grad_(), mu) is None
