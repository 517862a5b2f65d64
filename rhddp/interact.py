"""The real-time interaction's session, free of any GUI toolkit (issue 7, docs/design.md §6).

One swimmer, one target the user moves, a set of named controllers to switch between (the
library's nearest-neighbour controller, online receding-horizon DDP), optional
angular-velocity limits, and a divergence indicator. An app (``experiments/interact/``)
gives the mouse and the keys their meaning, calls the plain methods of
:class:`InteractionSession` and draws the :class:`Frame` that :meth:`InteractionSession.tick`
returns; tests call the same methods directly.

- ``set_target(x, y)`` puts the target at the world point ``(x, y)`` (m);
- ``toggle_pause()``, ``reset()``, ``set_speed(v)``, ``toggle_limits()``,
  ``set_mode(name)`` / ``next_mode()``, ``clear_trail()`` change the session's state;
- ``tick(elapsed)`` advances the simulation by the control steps due (``speed`` steps per
  call, or ``speed · elapsed / dt`` when the caller passes the wall-clock time since the
  last tick) and returns what to draw.

Each control step: stored state ``z`` (:meth:`rhddp.system.StoredCoordinates.to_stored`; the
swimmer's internal state), torques ``u`` from the active controller, limits (the system's),
divergence check (the system's), plant step. The plant is a :class:`rhddp.system.System` or
a plant with a registered adapter (the swimmer) that also draws itself: ``joints(x)``, and,
without ``x0``, ``straight_state()``. A step that diverges (the checks
and bounds of :func:`rhddp.simulate.simulate`) is not applied: the swimmer freezes at its last
finite state until ``reset``.

Shapes: one swimmer, no batch dimension in this API: ``x (n,)``, positions ``(2,)``,
``joints (d+1, 2)`` nose first, ``trail (K, 2)``, torques ``(m,)``; controllers are called on
``(1, nz)`` batches.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from rhddp.controller import Controller, Limits
from rhddp.system import Divergence, as_system


def check_step(swimmer, u: torch.Tensor, x_next: torch.Tensor, bounds) -> Divergence:
    """Why a step with torques ``u (m,)`` to ``x_next (n,)`` diverged, or ``NONE``.

    The checks of :func:`rhddp.simulate.simulate`, in its order, for one plant
    (:meth:`rhddp.system.System.divergence`; the swimmer's
    :func:`rhddp.swimmer.divergence.check_divergence`).
    """
    return Divergence(int(as_system(swimmer).divergence(u, x_next, bounds)))


@dataclass(frozen=True)
class Frame:
    """What to draw after a tick.

    t: simulated time (s); step: control steps since the last reset; joints ``(d+1, 2)``;
    nose ``(2,)``; trail ``(K, 2)`` the nose's last positions; target ``(2,)``; distance:
    nose to target (m); torque ``(m,)`` the last applied torques; mode: the active
    controller's name; limits_on / angular_velocity_limit: the limits' state; paused; speed:
    the speed-up factor; divergence: :class:`Divergence` (``NONE`` while all is well);
    steps: control steps taken by this tick; control_time: mean wall-clock seconds of one
    controller call in the last tick that stepped (NaN before the first); index: the nearest
    library point of the last control (−1: none, e.g. MPC); sweeps: the DDP iterations of
    the last control (controllers with ``last_sweeps``, i.e. MPC; else None); realtime:
    achieved simulated seconds per wall-clock second (smoothed; NaN until ``tick`` gets
    ``elapsed``).
    """

    t: float
    step: int
    joints: np.ndarray
    nose: np.ndarray
    trail: np.ndarray
    target: np.ndarray
    distance: float
    torque: np.ndarray
    mode: str
    limits_on: bool
    angular_velocity_limit: float
    paused: bool
    speed: float
    divergence: Divergence
    steps: int
    control_time: float
    index: int
    sweeps: int | None
    realtime: float

    @property
    def torque_norm(self) -> float:
        return float(np.linalg.norm(self.torque))

    @property
    def diverged(self) -> bool:
        return self.divergence != Divergence.NONE

    def readout(self) -> str:
        """The on-screen text: time, distance, torque, controller, limits, status."""
        state = "paused" if self.paused else f"x{self.speed:g}"
        if math.isfinite(self.realtime) and not self.paused:
            state += f" (achieved x{self.realtime:.2f})"
        ctl = self.mode
        if math.isfinite(self.control_time):
            ctl += f"  {1e3 * self.control_time:.1f} ms/step"
        if self.index >= 0:
            ctl += f"  nearest point {self.index}"
        if self.sweeps is not None:
            ctl += f"  {self.sweeps} DDP sweep{'s' if self.sweeps != 1 else ''}"
        lim = (f"on (|joint rate| <= {self.angular_velocity_limit:g} rad/s)"
               if self.limits_on else "off")
        status = (f"DIVERGED: {self.divergence.message} (r: reset)" if self.diverged
                  else "ok")
        return "\n".join((
            f"t {self.t:7.2f} s   {state}",
            f"distance {self.distance:6.2f} m   |torque| {self.torque_norm:6.2f}",
            f"controller {ctl}",
            f"limits {lim}",
            f"status {status}",
        ))

    def as_dict(self) -> dict:
        """A JSON-ready summary (no arrays but the positions)."""
        return {
            "t": self.t, "step": self.step, "nose": self.nose.tolist(),
            "target": self.target.tolist(), "distance": self.distance,
            "torque_norm": self.torque_norm, "mode": self.mode, "index": self.index,
            "sweeps": self.sweeps, "limits_on": self.limits_on,
            "paused": self.paused, "speed": self.speed, "divergence": self.divergence.name,
        }


class InteractionSession:
    """One interactively controlled swimmer; see the module docstring.

    Args:
        swimmer: the plant (:class:`rhddp.swimmer.Swimmer`, or a :class:`rhddp.system.System`
            that also has ``joints(x)`` and, without ``x0``, ``straight_state()``).
        controllers: name -> controller on internal states ``(1, nz)``; :meth:`next_mode`
            cycles through them in this order. Limits are applied here, so build them
            without limits. A controller with a ``reset()`` method (the MPC warm start) is
            reset when it becomes active and on ``reset``.
        mode: the first active controller (default: the first one).
        angular_velocity_limit: the limit (rad/s) :meth:`toggle_limits` switches on and off.
        limits_on: whether the limit is on at the start.
        bounds: divergence bounds (None: the system's defaults; the swimmer's
            :class:`rhddp.swimmer.DivergenceBounds`).
        x0: ``(n,)`` start state (default: straight, at rest, at the origin).
        target: ``(2,)`` first target (default: 5 m ahead of the nose).
        trail_length: nose positions kept for the trail.
        speed: the speed-up factor at the start (simulated seconds per wall-clock second).
    """

    def __init__(
        self,
        swimmer,
        controllers: Mapping[str, Controller],
        *,
        mode: str | None = None,
        angular_velocity_limit: float = 2.0,
        limits_on: bool = False,
        bounds=None,
        x0: torch.Tensor | None = None,
        target=None,
        trail_length: int = 200,
        speed: float = 1.0,
    ) -> None:
        if not controllers:
            raise ValueError("at least one controller is needed")
        self.swimmer = swimmer
        self.system = as_system(swimmer)
        self.controllers = dict(controllers)
        self.modes = list(self.controllers)
        mode = self.modes[0] if mode is None else mode
        if mode not in self.controllers:
            raise ValueError(f"mode must be one of {self.modes}, got {mode!r}")
        self.set_speed(speed)
        self.limits_value = float(angular_velocity_limit)
        Limits(angular_velocity=self.limits_value)  # validates the value
        self.limits_on = bool(limits_on)
        self.bounds = bounds
        dtype = self.system.dtype
        self.x0 = (swimmer.straight_state() if x0 is None else x0.to(dtype)).clone()
        self.system.check_state(self.x0, "x0")
        if self.x0.ndim != 1:
            raise ValueError(f"x0 must have shape ({self.system.state_dim},), got "
                             f"{tuple(self.x0.shape)}")
        nose0 = self.system.marker(self.x0)
        self.target0 = (nose0 + torch.tensor([-5.0, 0.0], dtype=dtype) if target is None
                        else torch.as_tensor(target, dtype=dtype).clone())
        if self.target0.shape != (2,):
            raise ValueError(f"target must have shape (2,), got {tuple(self.target0.shape)}")
        self.trail_length = int(trail_length)
        self.mode = mode
        self.paused = False
        self._realtime = math.nan
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the start state and first target; clears divergence, trail, time."""
        self.x = self.x0.clone()
        self.target = self.target0.clone()
        self.step_count = 0
        self.divergence = Divergence.NONE
        self.u = torch.zeros(self.system.action_dim, dtype=self.system.dtype)
        self.index, self.sweeps = -1, None
        self.trail: deque[np.ndarray] = deque(maxlen=self.trail_length)
        self.trail.append(self.nose_np())
        self._due = 0.0
        self._control_time = math.nan
        self._reset_controller()

    @property
    def t(self) -> float:
        return self.step_count * self.system.dt

    @property
    def limits(self) -> Limits | None:
        return Limits(angular_velocity=self.limits_value) if self.limits_on else None

    def nose_np(self) -> np.ndarray:
        return self.system.marker(self.x).numpy().copy()

    def distance(self) -> float:
        return float(torch.linalg.vector_norm(self.target - self.system.marker(self.x)))

    def _reset_controller(self) -> None:
        reset = getattr(self.controllers[self.mode], "reset", None)
        if callable(reset):
            reset()

    # ------------------------------------------------------------------ user actions
    def set_target(self, x: float, y: float) -> bool:
        """Put the target at the world point ``(x, y)`` (m); a non-finite point is ignored.

        Returns whether the target moved.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        self.target = torch.tensor([float(x), float(y)], dtype=self.system.dtype)
        return True

    def toggle_pause(self) -> None:
        """Pause or resume: paused, ``tick`` takes no steps (the target can still move)."""
        self.paused = not self.paused

    def set_speed(self, speed: float) -> None:
        """The speed-up factor: simulated seconds per wall-clock second (> 0)."""
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"speed must be positive and finite, got {speed!r}")
        self.speed = float(speed)

    def toggle_limits(self) -> None:
        """Switch the angular-velocity limit on or off."""
        self.limits_on = not self.limits_on

    def clear_trail(self) -> None:
        """Forget the nose trail but for the nose's current position."""
        self.trail.clear()
        self.trail.append(self.nose_np())

    def next_mode(self) -> None:
        """Switch to the controller after the active one (in the order given, cyclically)."""
        self.set_mode(self.modes[(self.modes.index(self.mode) + 1) % len(self.modes)])

    def set_mode(self, mode: str) -> None:
        if mode not in self.controllers:
            raise ValueError(f"mode must be one of {self.modes}, got {mode!r}")
        self.mode = mode
        self._reset_controller()

    # ------------------------------------------------------------------ time
    def control_step(self) -> float:
        """One control step of ``dt``; returns the controller's wall-clock time (s).

        Does nothing (returns 0) once diverged.
        """
        if self.divergence != Divergence.NONE:
            return 0.0
        sw = self.system
        z = sw.coordinates.to_stored(self.x[None], self.target[None])
        t0 = time.perf_counter()
        out = self.controllers[self.mode](z)
        spent = time.perf_counter() - t0
        u = sw.apply_limits(out.u.to(sw.dtype), z, self.limits)[0]
        self.u = u
        self.index = int(out.index[0]) if out.index.numel() else -1
        sweeps = getattr(self.controllers[self.mode], "last_sweeps", None)
        self.sweeps = int(sweeps[0]) if sweeps is not None else None
        if bool(torch.isfinite(u).all()):
            x_next = sw.step(self.x, u)
        else:
            x_next = torch.full_like(self.x, math.nan)
        why = check_step(sw, u, x_next, self.bounds)
        if why != Divergence.NONE:
            self.divergence = why  # frozen at the last finite state, as in simulate()
            return spent
        self.x = x_next
        self.step_count += 1
        self.trail.append(self.nose_np())
        return spent

    def tick(self, elapsed: float | None = None) -> Frame:
        """Advance by the control steps due and return the frame to draw.

        Args:
            elapsed: wall-clock seconds since the previous tick. ``None``: one frame of one
                control period (``speed`` steps, fractional speeds accumulate). Given, the
                simulation keeps real time times ``speed``: ``speed · elapsed / dt`` steps
                are due, at most ``ceil(speed) + 1`` per tick (``ceil(speed)`` when the
                controller cannot keep up); the rest is dropped, not accumulated.
        """
        dt = self.system.dt
        steps, spent = 0, 0.0
        if not self.paused and self.divergence == Divergence.NONE:
            self._due += self.speed * (1.0 if elapsed is None else elapsed / dt)
            due = math.floor(self._due + 1e-9)
            self._due -= due  # the fraction carries over; steps past the cap are dropped
            n = due
            if elapsed is not None:
                slow = self._last_control_time() > dt
                n = min(n, math.ceil(self.speed) + (0 if slow else 1))
            for _ in range(n):
                if self.divergence != Divergence.NONE:
                    break
                spent += self.control_step()
                steps += 1
            if elapsed is not None and elapsed > 0:
                rt = steps * dt / elapsed
                self._realtime = rt if math.isnan(self._realtime) else (
                    0.8 * self._realtime + 0.2 * rt)
        if steps:
            self._control_time = spent / steps
        return self.frame(steps=steps)

    def _last_control_time(self) -> float:
        return self._control_time if math.isfinite(self._control_time) else 0.0

    def frame(self, steps: int = 0) -> Frame:
        """The current frame, without stepping."""
        joints = self.swimmer.joints(self.x).numpy().copy()
        nose = joints[0]
        return Frame(
            t=self.t, step=self.step_count, joints=joints, nose=nose,
            trail=np.array(self.trail), target=self.target.numpy().copy(),
            distance=self.distance(), torque=self.u.numpy().copy(), mode=self.mode,
            limits_on=self.limits_on, angular_velocity_limit=self.limits_value,
            paused=self.paused, speed=self.speed, divergence=self.divergence, steps=steps,
            control_time=self._control_time, index=self.index, sweeps=self.sweeps,
            realtime=self._realtime,
        )
