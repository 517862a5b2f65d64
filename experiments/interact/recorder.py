"""Rerun recording of an interactive session (``experiments.interact record=...``).

Frames are logged as they are drawn, on the timelines ``t`` (simulated seconds) and
``step`` (control steps since the last reset; a reset starts them again at 0, and the
``/events`` log says so). Unlike :func:`experiments.sinks.rerun_sink.recording`, the file is
written in place while the session runs, not renamed at the end, so a session that is
killed keeps what it had recorded.

Entities: ``/world/swimmer`` line strip of the links, ``/world/nose`` point,
``/world/trail`` the nose trail, ``/world/target`` a ring of the target radius;
``/plots/{distance,torque_norm,control_ms}`` scalars; ``/events`` text log (controller
switches, limits on/off, divergence, resets).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rhddp.interact import Frame

SWIMMER = (31, 119, 180, 255)
DIVERGED = (255, 127, 14, 255)
TARGET = (214, 39, 40, 255)
TRAIL = (127, 127, 127, 255)


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(origin="/world", name="swimmer"),
        rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/plots/{p}", name=p.replace("_", " "))
                       for p in ("distance", "torque_norm", "control_ms"))),
        column_shares=[3, 2]), collapse_panels=False)


class SessionRecorder:
    """Logs :class:`rhddp.interact.Frame` s to an explicit recording stream.

    Args:
        rec: the stream (opened by :func:`open_recording`, or any other).
        target_radius: radius of the target ring (m).
    """

    def __init__(self, rec: rr.RecordingStream, *, target_radius: float = 0.3) -> None:
        self.rec = rec
        self.radius = float(target_radius)
        self._last: Frame | None = None
        for name in ("distance", "torque_norm", "control_ms"):
            rec.log(f"/plots/{name}", rr.SeriesLines(names=[name]), static=True)

    def log(self, f: Frame) -> None:
        """Log ``f`` if anything changed since the last logged frame (paused frames are not)."""
        last, rec = self._last, self.rec
        if last is not None and f.step == last.step and np.array_equal(f.target, last.target) \
                and (f.mode, f.limits_on, f.divergence) == (last.mode, last.limits_on,
                                                            last.divergence):
            return
        rec.set_time("t", duration=f.t)
        rec.set_time("step", sequence=f.step)
        for text in self._events(last, f):
            rec.log("/events", rr.TextLog(text, level="INFO" if "diverged" not in text
                                          else "WARN"))
        color = DIVERGED if f.diverged else SWIMMER
        rec.log("/world/swimmer", rr.LineStrips2D([f.joints], colors=[color], radii=[0.04]))
        rec.log("/world/nose", rr.Points2D([f.nose], colors=[color], radii=[0.07]))
        if len(f.trail) > 1:
            rec.log("/world/trail", rr.LineStrips2D([f.trail], colors=[TRAIL], radii=[0.015]))
        rec.log("/world/target", rr.Ellipses2D(centers=[f.target],
                                               half_sizes=[[self.radius, self.radius]],
                                               colors=[TARGET], line_radii=[0.03]))
        if f.steps:
            rec.log("/plots/distance", rr.Scalars(f.distance))
            rec.log("/plots/torque_norm", rr.Scalars(f.torque_norm))
            if np.isfinite(f.control_time):
                rec.log("/plots/control_ms", rr.Scalars(1e3 * f.control_time))
        self._last = f

    @staticmethod
    def _events(last: Frame | None, f: Frame) -> list[str]:
        if last is None:
            return [f"start: controller {f.mode}, limits {'on' if f.limits_on else 'off'}"]
        out = []
        if f.step < last.step:
            out.append("reset")
        if f.mode != last.mode:
            out.append(f"controller {f.mode}")
        if f.limits_on != last.limits_on:
            out.append(f"limits {'on' if f.limits_on else 'off'}")
        if f.diverged and not last.diverged:
            out.append(f"diverged: {f.divergence.message}")
        return out


def open_recording(path: str | os.PathLike) -> rr.RecordingStream:
    """A recording streamed to ``path`` (``.rrd``); no viewer, never ``rr.init``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("rhddp-interact")
    rec.save(path, default_blueprint=blueprint())
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    rec.flush()
    rec.disconnect()
