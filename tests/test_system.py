"""The swimmer as the method's :class:`rhddp.system.System` (:mod:`rhddp.swimmer.system`) and
the data the method keeps about a system without importing it (issue 28 item 1).

Ground truths: the swimmer's own functions (``to_internal``, ``nose``, ``check_divergence``,
``swimmer_reward``) and its internal slices; the libraries of files and code that name only
``n_links`` get the layout those slices give.
"""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.library import TrajectoryLibrary, angle_period, swimmer_rates
from rhddp.settings import RecedingSettings, RewardWeights
from rhddp.simulate import MovingTargets
from rhddp.swimmer import Swimmer, internal_slices, to_internal
from rhddp.swimmer.divergence import check_divergence
from rhddp.swimmer.params import SwimmerParams
from rhddp.swimmer.reward import swimmer_reward
from rhddp.swimmer.system import SwimmerSystem, swimmer_metadata
from rhddp.swimmer.task import SwimmerTask
from rhddp.system import StoredCoordinates, System, as_system


@pytest.mark.parametrize("d", [3, 5, 10])
def test_the_swimmer_system_is_the_swimmer(d):
    sw = Swimmer(d)
    system = as_system(sw)
    assert isinstance(system, SwimmerSystem) and isinstance(system, System)
    assert isinstance(system.coordinates, StoredCoordinates)
    assert as_system(system) is system
    g = torch.Generator().manual_seed(d)
    x = sw.straight_state(batch_shape=(4,)) + 0.3 * torch.randn(4, sw.state_dim, generator=g,
                                                                dtype=sw.dtype)
    u = torch.randn(4, d - 1, generator=g, dtype=sw.dtype)
    target = torch.randn(4, 2, generator=g, dtype=sw.dtype)
    c = system.coordinates
    assert torch.equal(c.to_stored(x, target), to_internal(sw, x, target))
    assert torch.equal(system.step(x, u), sw.step(x, u))
    assert torch.equal(system.marker(x), sw.nose(x))
    assert torch.equal(system.divergence(u, x), check_divergence(sw, u, x))
    assert torch.equal(system.reward(x, u, target, 2.0, 0.04),
                       swimmer_reward(sw, x, u, target, 2.0, 0.04))
    z = c.to_stored(x, target)
    torch.testing.assert_close(c.distance(z),
                               torch.linalg.vector_norm(target - sw.nose(x), dim=-1))
    st = RecedingSettings()
    task = c.problem(st)
    assert isinstance(task, SwimmerTask) and task.coordinates == "internal"
    assert (task.cx, task.cu, task.reward_form) == (st.cx, st.cu, st.reward_form)
    assert c.metadata(st) == swimmer_metadata(sw, cx=st.cx, cu=st.cu)
    # the periodic coordinates and the rates are the internal slices'
    sl = internal_slices(d)
    want = torch.zeros(c.stored_dim, dtype=sw.dtype)
    want[sl["REL_ANG"]] = 2 * math.pi
    assert c.stored_dim == 2 * d + 3 and torch.equal(c.period, want)
    assert torch.equal(angle_period(d), want)
    w = list(range(sl["ANGVEL"].start, sl["ANGVEL"].stop))
    assert c.rates == swimmer_rates(d) == tuple(zip(w[1:], w[:-1], strict=True))


def test_a_library_naming_only_n_links_is_a_swimmer_library():
    d = 4
    P, nz = 3, 2 * d + 3
    lib = TrajectoryLibrary(z=torch.zeros(P, nz, dtype=torch.float64),
                            u=torch.zeros(P, d - 1, dtype=torch.float64),
                            K=torch.zeros(P, d - 1, nz, dtype=torch.float64),
                            metadata={"n_links": d})
    assert torch.equal(lib.period, angle_period(d)) and lib.rates == swimmer_rates(d)
    other = TrajectoryLibrary(z=torch.zeros(P, 4, dtype=torch.float64),
                              u=torch.zeros(P, 1, dtype=torch.float64),
                              K=torch.zeros(P, 1, 4, dtype=torch.float64),
                              metadata={"period": [0.0, 2 * math.pi, 0.0, 0.0]})
    assert other.period.tolist() == [0.0, 2 * math.pi, 0.0, 0.0] and other.rates is None
    with pytest.raises(ValueError, match="n_links"):
        TrajectoryLibrary(z=torch.zeros(P, 4, dtype=torch.float64),
                          u=torch.zeros(P, 1, dtype=torch.float64),
                          K=torch.zeros(P, 1, 4, dtype=torch.float64), metadata={})
    other.metadata["system"] = "cartpole"
    other.check_compatible({"system": "cartpole", "n_links": 3})  # names only one side has
    with pytest.raises(ValueError, match="system"):
        other.check_compatible({"system": "acrobot"})


def test_the_method_defaults_are_the_swimmer_defaults():
    """The method's settings name no swimmer module; their values are the swimmer's."""
    from rhddp.swimmer import params

    assert params.RewardWeights is RewardWeights
    assert (RecedingSettings().cx, RecedingSettings().cu) == (params.CX, params.CU)
    assert MovingTargets(torch.zeros(2)).dt == SwimmerParams().dt


def test_a_plant_that_is_no_system_is_refused():
    with pytest.raises(TypeError, match="System"):
        as_system(object())
