"""Bad input gives a clear ValueError/TypeError naming the offending argument (issue 2, item 5).

Not a torch broadcasting error or an IndexError from deep inside. Each case checks the
exception type and that the message names the argument (``pytest.raises(match=...)``).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import torch

from rhddp import Swimmer, from_internal, internal_dim, to_internal

NAN, INF = math.nan, math.inf
D = 3  # n = 10, m = 2
N, M = 4 + 2 * D, D - 1


def f64(*shape, fill=0.0):
    return torch.full(shape, fill, dtype=torch.float64)


@pytest.fixture(scope="module")
def sw():
    return Swimmer(D)


# ---------------------------------------------------------------------------- constructor
@pytest.mark.parametrize("n_links", [1, 0, -3])
def test_too_few_links(n_links):
    with pytest.raises(ValueError, match=r"n_links.*at least 2"):
        Swimmer(n_links)


@pytest.mark.parametrize("n_links", [3.0, "3", True, None, 2.5])
def test_non_int_links(n_links):
    with pytest.raises(TypeError, match="n_links"):
        Swimmer(n_links)


@pytest.mark.parametrize("name", ["link_length", "link_mass"])
@pytest.mark.parametrize(
    "value, exc",
    [
        (0.0, ValueError),
        (-1.0, ValueError),
        (NAN, ValueError),
        (INF, ValueError),
        ([1.0, 2.0], ValueError),  # two values for three links
        ([1.0, 1.0, 1.0, 1.0], ValueError),
        ([[1.0, 1.0, 1.0]], ValueError),
        ([1.0, -1.0, 1.0], ValueError),
        ([1.0, NAN, 1.0], ValueError),
        ([1.0, 0.0, 1.0], ValueError),
        ("abc", TypeError),
    ],
    ids=repr,
)
def test_bad_per_link_values(name, value, exc):
    with pytest.raises(exc, match=name):
        Swimmer(D, **{name: value})


@pytest.mark.parametrize("dt", [0.0, -0.05, NAN, INF])
def test_bad_dt_value(dt):
    with pytest.raises(ValueError, match="dt"):
        Swimmer(D, dt=dt)


@pytest.mark.parametrize("dt", ["0.05", None, [0.05]])
def test_bad_dt_type(dt):
    with pytest.raises(TypeError, match="dt"):
        Swimmer(D, dt=dt)


@pytest.mark.parametrize("kn, kt", [(0.3, 0.3), (0.2, 0.3), (1.0, 1.0 + 1e-12)])
def test_kn_not_greater_than_kt(kn, kt):
    with pytest.raises(ValueError, match=r"kn.*kt"):
        Swimmer(D, kn=kn, kt=kt)


@pytest.mark.parametrize(
    "kw, name",
    [({"kt": 0.0}, "kt"), ({"kt": -0.1}, "kt"), ({"kt": NAN}, "kt"), ({"kn": 0.0}, "kn"),
     ({"kn": -7.5}, "kn"), ({"kn": INF}, "kn")],
    ids=repr,
)
def test_non_positive_drag(kw, name):
    with pytest.raises(ValueError, match=name):
        Swimmer(D, **kw)


@pytest.mark.parametrize("dtype", [torch.float16, torch.int64, torch.complex128, "float64",
                                   np.float64])
def test_bad_dtype(dtype):
    with pytest.raises(TypeError, match="dtype"):
        Swimmer(D, dtype=dtype)


@pytest.mark.parametrize("backend", ["cuda", "Numba", "", None])
def test_bad_backend(backend):
    with pytest.raises(ValueError, match="backend"):
        Swimmer(D, backend=backend)


# ---------------------------------------------------------------------------- calls
CALLS = ["dynamics", "step", "step_jacobians"]


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("shape", [(N + 1,), (N - 1,), (), (4, N, 1), (N, 4)], ids=str)
def test_wrong_state_shape(sw, call, shape):
    with pytest.raises(ValueError, match=rf"x must have shape \(\.\.\., {N}\)"):
        getattr(sw, call)(f64(*shape), f64(M))


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("shape", [(M + 1,), (M - 1,), (), (M, 1)], ids=str)
def test_wrong_action_shape(sw, call, shape):
    with pytest.raises(ValueError, match=rf"u must have shape \(\.\.\., {M}\)"):
        getattr(sw, call)(f64(N), f64(*shape))


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("dtype", [torch.float32, torch.int64, torch.complex128, torch.bool])
def test_wrong_dtypes(sw, call, dtype):
    with pytest.raises(TypeError, match=r"x has dtype"):
        getattr(sw, call)(torch.zeros(N, dtype=dtype), f64(M))
    with pytest.raises(TypeError, match=r"u has dtype"):
        getattr(sw, call)(f64(N), torch.zeros(M, dtype=dtype))


def test_float32_swimmer_rejects_float64():
    sw32 = Swimmer(D, dtype=torch.float32)
    with pytest.raises(TypeError, match=r"x has dtype torch.float64"):
        sw32.step(f64(N), torch.zeros(M))


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("value", [np.zeros(N), [0.0] * N, 0.0, None],
                         ids=lambda v: type(v).__name__)
def test_non_tensor_state(sw, call, value):
    with pytest.raises(TypeError, match=r"x must be a torch.Tensor"):
        getattr(sw, call)(value, f64(M))


@pytest.mark.parametrize("call", CALLS)
def test_non_tensor_action(sw, call):
    with pytest.raises(TypeError, match=r"u must be a torch.Tensor"):
        getattr(sw, call)(f64(N), np.zeros(M))


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("bad", [NAN, INF, -INF])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_non_finite_inputs(call, bad, dtype):
    sw = Swimmer(D, dtype=dtype)
    x, u = torch.zeros(5, N, dtype=dtype), torch.zeros(5, M, dtype=dtype)
    x_bad, u_bad = x.clone(), u.clone()
    x_bad[3, 7] = bad
    u_bad[1, 0] = bad
    with pytest.raises(ValueError, match=r"x contains NaN or inf"):
        getattr(sw, call)(x_bad, u)
    with pytest.raises(ValueError, match=r"u contains NaN or inf"):
        getattr(sw, call)(x, u_bad)


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("bx, bu", [((3,), (4,)), ((2, 3), (2,)), ((5, 1), (2, 4))], ids=str)
def test_non_broadcastable_batches(sw, call, bx, bu):
    with pytest.raises(ValueError, match=r"batch shapes of x .* and u .* do not broadcast"):
        getattr(sw, call)(f64(*bx, N), f64(*bu, M))


GEOMETRY = ["link_centres", "joints", "nose", "link_velocities", "kinetic_energy",
            "drag_power"]


def _misses(calls, exc, pattern):
    """The calls (label, thunk) that do not raise ``exc`` matching ``pattern``, with what
    they did instead."""
    misses = []
    for label, thunk in calls:
        try:
            thunk()
        except exc as e:
            if not re.search(pattern, str(e)):
                misses.append(f"{label}: {type(e).__name__}: {e}")
        except Exception as e:  # noqa: BLE001 - reported, not swallowed
            misses.append(f"{label}: {type(e).__name__}: {str(e)[:80]}")
        else:
            misses.append(f"{label}: no error")
    return misses


def test_geometry_rejects_wrong_state_shape(sw):
    """The public geometry methods validate ``x`` like dynamics does (no silent slicing of a
    wrongly sized state, no broadcasting error from inside)."""
    calls = [(f"{m}{shape}", lambda m=m, shape=shape: getattr(sw, m)(f64(*shape)))
             for m in GEOMETRY for shape in [(N + 1,), (N - 1,), (7, N + 2)]]
    calls.append(("joint_power u(M+1)", lambda: sw.joint_power(f64(N), f64(M + 1))))
    misses = _misses(calls, ValueError, r"(x|u) must have shape")
    assert not misses, "no clear ValueError for:\n" + "\n".join(misses)


def test_geometry_rejects_wrong_dtype(sw):
    calls = [(m, lambda m=m: getattr(sw, m)(torch.zeros(N, dtype=torch.float32)))
             for m in GEOMETRY]
    misses = _misses(calls, TypeError, r"x has dtype")
    assert not misses, "no clear TypeError for:\n" + "\n".join(misses)


# ---------------------------------------------------------------------------- coordinates
@pytest.mark.parametrize("shape", [(3,), (1,), (), (4, 2, 1)], ids=str)
def test_to_internal_bad_target_shape(sw, shape):
    with pytest.raises(ValueError, match=r"target must have shape \(\.\.\., 2\)"):
        to_internal(sw, f64(N), f64(*shape))


def test_to_internal_bad_target_type_dtype_values(sw):
    with pytest.raises(TypeError, match="target must be a torch.Tensor"):
        to_internal(sw, f64(N), [1.0, 2.0])
    with pytest.raises(TypeError, match="target has dtype"):
        to_internal(sw, f64(N), torch.zeros(2))
    with pytest.raises(ValueError, match="target contains NaN"):
        to_internal(sw, f64(N), torch.tensor([NAN, 0.0], dtype=torch.float64))


def test_to_internal_bad_state(sw):
    with pytest.raises(ValueError, match=r"x must have shape"):
        to_internal(sw, f64(N + 1), f64(2))
    with pytest.raises(ValueError, match=r"x contains NaN"):
        to_internal(sw, f64(N, fill=NAN), f64(2))


def test_to_internal_non_broadcastable_target(sw):
    with pytest.raises(ValueError, match="target"):
        to_internal(sw, f64(3, N), f64(4, 2))


def test_from_internal_bad_z(sw):
    n_int = internal_dim(D)
    with pytest.raises(ValueError, match=rf"z must have shape \(\.\.\., {n_int}\)"):
        from_internal(sw, f64(n_int + 1))
    with pytest.raises(ValueError, match="z must have shape"):
        from_internal(sw, f64())
    with pytest.raises(TypeError, match="z must be a"):
        from_internal(sw, np.zeros(n_int))
    with pytest.raises(TypeError, match="z must be a"):
        from_internal(sw, torch.zeros(n_int))


def test_from_internal_non_finite_z(sw):
    z = f64(internal_dim(D))
    z[4] = NAN
    with pytest.raises(ValueError, match="z contains NaN"):
        from_internal(sw, z)


@pytest.mark.parametrize(
    "pose", [f64(2), f64(4), f64(3, 2)], ids=["(2,)", "(4,)", "(3, 2)"]
)
def test_from_internal_bad_pose_last_dim(sw, pose):
    with pytest.raises(ValueError, match=r"pose must have shape \(\.\.\., 3\)"):
        from_internal(sw, f64(internal_dim(D)), pose)


def test_from_internal_scalar_pose(sw):
    with pytest.raises(ValueError, match=r"pose must have shape \(\.\.\., 3\)"):
        from_internal(sw, f64(internal_dim(D)), 5.0)


def test_from_internal_non_broadcastable_pose(sw):
    with pytest.raises(ValueError, match="pose"):
        from_internal(sw, f64(3, internal_dim(D)), f64(4, 3))


def test_from_internal_non_numeric_pose(sw):
    with pytest.raises(TypeError, match="pose"):
        from_internal(sw, f64(internal_dim(D)), "origin")


def test_from_internal_non_finite_pose(sw):
    with pytest.raises(ValueError, match="pose"):
        from_internal(sw, f64(internal_dim(D)), torch.tensor([0.0, NAN, 0.0],
                                                              dtype=torch.float64))
