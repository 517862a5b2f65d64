"""The real-time interaction session (issue 7), toolkit-free (``rhddp.interact``): driven by
the app's mouse and key bindings with synthetic events, its pacing, its divergence check and
its controllers (the library, MPC, limits). The app itself is tested in ``test_interact.py``.

Ground truth for "the swimmer follows the target": the session's closed loop reproduces
:func:`rhddp.simulate.simulate` step for step with the same controller and target.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from interact_fixtures import Constant, ahead, session_with

from experiments.interact.bindings import KEYS, SPEEDS, Bindings
from rhddp.controller import LibraryController, Limits
from rhddp.interact import check_step
from rhddp.mpc import MPCController
from rhddp.receding import RecedingSettings
from rhddp.simulate import Divergence, FixedTargets, simulate
from rhddp.swimmer.params import DivergenceBounds

pytest_plugins = ["interact_fixtures"]


# ---------------------------------------------------------------------- session: events
def test_press_drag_release_move_the_target_where_the_events_say(swimmer):
    s = session_with(swimmer, {"zero": Constant(2)})
    b = Bindings(s)
    b.press(1.0, 2.0)
    assert b.dragging and s.target.tolist() == [1.0, 2.0]
    assert b.drag(3.0, -4.5) and s.target.tolist() == [3.0, -4.5]
    assert not b.drag(None, None) and s.target.tolist() == [3.0, -4.5]  # left the axes
    b.release()
    assert not b.drag(7.0, 7.0) and s.target.tolist() == [3.0, -4.5]  # no button: no move
    b.press(-2.0, 0.5)  # a click anywhere puts the target there
    b.release()
    f = s.tick()
    assert f.target.tolist() == [-2.0, 0.5]
    assert f.distance == pytest.approx(float(np.linalg.norm(f.target - f.nose)))


def test_keys(swimmer):
    lib_ctl, other = Constant(2), Constant(2, 0.1)
    s = session_with(swimmer, {"a": lib_ctl, "b": other})
    b = Bindings(s)
    assert b.key(" ") == "pause" and s.paused
    assert s.tick().steps == 0 and s.t == 0.0
    b.key("p")
    assert not s.paused and s.tick().steps == 1
    for _ in range(10):
        b.key("+")
    assert s.speed == SPEEDS[-1]
    for _ in range(10):
        b.key("-")
    assert s.speed == SPEEDS[0]
    b.key("=")
    assert s.speed == SPEEDS[1]
    assert s.limits is None and b.key("l") == "limits"
    assert s.limits == Limits(angular_velocity=2.0) and s.tick().limits_on
    resets = other.resets
    assert b.key("m") == "mode" and s.mode == "b" and other.resets == resets + 1
    b.key("m")
    assert s.mode == "a"
    b.press(3.0, 3.0)
    for _ in range(4):
        s.tick()
    assert s.step_count > 0 and len(s.trail) > 1
    b.key("c")
    assert len(s.trail) == 1
    b.key("r")
    assert s.step_count == 0 and s.t == 0.0 and torch.equal(s.x, s.x0)
    assert torch.equal(s.target, s.target0)
    assert b.key("x") is None and b.key(None) is None
    assert b.key("q") == "quit" and b.quit_requested
    assert set(KEYS.values()) == {"pause", "reset", "faster", "slower", "limits", "mode",
                                  "clear", "quit"}


def test_speed_and_real_time_pacing(swimmer):
    s = session_with(swimmer, {"zero": Constant(2)}, speed=2.0)
    assert s.tick().steps == 2
    s.speed = 0.5
    assert [s.tick().steps for _ in range(4)] == [0, 1, 0, 1]
    s.speed = 1.0
    assert s.tick(elapsed=0.1).steps == 2  # two control periods of wall-clock time
    assert s.tick(elapsed=10.0).steps == 2  # a stall is not caught up: at most ceil(1) + 1
    assert s.tick(elapsed=0.01).steps == 0  # a fifth of a period ...
    assert sum(s.tick(elapsed=0.01).steps for _ in range(4)) == 1  # ... accumulates



# ---------------------------------------------------------------------- session: control
def test_swimmer_follows_the_target_exactly_as_in_simulate(swimmer, library):
    """Drag the target to a point ahead-left of the nose; the session's closed loop is
    simulate()'s, step for step, and the distance to the target shrinks."""
    ctl = LibraryController(library)
    s = session_with(swimmer, {"library": ctl})
    b = Bindings(s)
    path = [ahead(s, -1.0 * k, 0.4 * k) for k in range(1, 6)]  # ends 5 m ahead, 2 m left
    b.press(*path[0])
    for p in path[1:]:
        b.drag(*p)
    b.release()
    assert s.target.tolist() == list(path[-1])
    T = 60
    frames = [s.tick() for _ in range(T)]
    ref = simulate(swimmer, ctl, s.x0[None], FixedTargets(s.target), T)
    torch.testing.assert_close(s.x, ref.states[0, -1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(frames[-1].trail[-1], ref.noses[0, -1].numpy(), atol=1e-12)
    assert frames[-1].index == int(ref.index[0, -1]) >= 0
    assert f"nearest point {frames[-1].index}" in frames[-1].readout()
    d = np.array([f.distance for f in frames])
    assert d[0] > 5.0 and d[-1] < d[0] - 1.0
    assert (d[20::20] < d[0:-20:20]).all()  # and keeps shrinking
    assert not any(f.diverged for f in frames)


@pytest.mark.parametrize(("value", "why"), [(math.nan, Divergence.NON_FINITE),
                                            (500.0, Divergence.TORQUE)])
def test_divergence_indicator_flips_and_freezes_the_swimmer(swimmer, value, why):
    bad, good = Constant(2, value), Constant(2)
    s = session_with(swimmer, {"good": good, "bad": bad})
    b = Bindings(s)
    f = s.tick()
    assert f.divergence == Divergence.NONE and not f.diverged and "status ok" in f.readout()
    x = s.x.clone()
    b.key("m")
    f = s.tick()
    assert f.divergence == why and f.diverged
    assert "DIVERGED" in f.readout() and why.message in f.readout()
    assert torch.equal(s.x, x) and f.step == 1  # frozen at the last finite state
    calls = bad.calls
    assert s.tick().steps == 0 and bad.calls == calls  # no more control once diverged
    b.key("r")  # clears the indicator; the same controller diverges again
    assert s.divergence == Divergence.NONE and s.tick().divergence == why
    b.key("r")
    b.key("m")
    assert s.mode == "good" and s.tick().divergence == Divergence.NONE


def test_check_step_matches_simulate_bounds(swimmer):
    b = DivergenceBounds(max_torque=1.0, max_angular_velocity=2.0, max_energy=5.0)
    x = swimmer.straight_state()
    u = torch.zeros(2, dtype=torch.float64)
    assert check_step(swimmer, u, x, b) == Divergence.NONE
    assert check_step(swimmer, u + 2.0, x, b) == Divergence.TORQUE
    assert check_step(swimmer, u, x * math.nan, b) == Divergence.NON_FINITE
    spin = x.clone()
    spin[swimmer.ANGVEL] = torch.tensor([0.0, 3.0, 0.0])
    assert check_step(swimmer, u, spin, b) == Divergence.ANGULAR_VELOCITY
    fast = x.clone()
    fast[swimmer.VEL] = torch.tensor([2.0, 0.0])
    assert check_step(swimmer, u, fast, b) == Divergence.ENERGY


def test_limits_are_applied_to_the_controller_output(swimmer):
    """With the limit on, a torque that pumps a joint spinning past the limit is zeroed."""
    x0 = swimmer.straight_state()
    x0[swimmer.ANGVEL] = torch.tensor([0.0, 3.0, 0.0])  # joint rates +3 and -3 rad/s
    pump = Constant(2, -1.0)  # u * rel < 0 on joint 1: pumping
    s = session_with(swimmer, {"c": pump}, x0=x0, limits_on=True)
    s.tick()
    assert s.u.tolist() == [0.0, -1.0]
    s = session_with(swimmer, {"c": pump}, x0=x0, limits_on=False)
    s.tick()
    assert s.u.tolist() == [-1.0, -1.0]


def test_switch_to_mpc_and_back(swimmer, library):
    mpc = MPCController(swimmer, RecedingSettings(horizon=10, first_iterations=5,
                                                  warm_iterations=1))
    s = session_with(swimmer, {"library": LibraryController(library), "mpc": mpc})
    b = Bindings(s)
    s.tick()
    b.key("m")
    assert s.mode == "mpc" and mpc.U is None
    f = s.tick()
    assert f.mode == "mpc" and f.steps == 1 and mpc.U is not None
    assert math.isfinite(f.control_time) and "controller mpc" in f.readout()
    assert f.index == -1 and 1 <= f.sweeps <= 5  # the cold solve: first_iterations
    f = s.tick()
    assert f.sweeps == 1 and "1 DDP sweep\n" in f.readout()  # a warm one
    b.key("m")
    b.key("m")
    assert mpc.U is None  # a fresh cold start each time it becomes active

