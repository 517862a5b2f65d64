"""Rerun recordings of a run: the swimmers in 2-D over time, the library, time series.

Only :func:`recording` opens a recording (a file sink, no viewer, never ``rr.init``); every
``log_*`` helper takes the :class:`rerun.RecordingStream` explicitly and plain numpy arrays,
and sends whole series at once with ``send_columns``.

Entities (``e`` = episode ``000``, ``001``, …; ``k`` = library trajectory):

- ``/world/e/swimmer`` line strip of the links, ``/world/e/nose`` point, ``/world/e/trail``
  the nose's last positions, ``/world/e/target`` a ring of the reach radius;
- ``/plots/{torque,angular_velocity,reward,value,nn_index,distance}/e`` scalars;
- ``/events/e`` text lines: the episode's start, its target jumps, its divergence;
- ``/library/k/swimmer``, ``/library/k/nose_path`` and
  ``/library/k/target`` (static), ``/library/stored`` the nose positions of every stored
  point; ``/library_plots/{V0,sweeps}/k`` scalars.

Timelines: ``step`` (control step) and ``time`` (s) carry everything that changes, the
episodes and the library's trajectories alike (a receding step is one control step of the
plant), so every view of the blueprint shows data on the timeline it opens on (``time``,
:data:`TIMELINE`); the library's series also carry ``receding_step``. Read back without a
viewer with ``rerun.chunk.RrdReader``.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from experiments.rundir import atomic_path

#: The timeline the recordings' blueprint opens on.
TIMELINE = "time"
PLOTS = ("torque", "angular_velocity", "reward", "value", "nn_index", "distance")
#: The series of the divergence study's blueprint (:func:`blueprint` with ``study``).
STUDY_PLOTS = ("torque", "nn_index", "distance", "angular_velocity")

_PALETTE = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
], dtype=np.uint8)


def color(i: int) -> np.ndarray:
    return _PALETTE[i % len(_PALETTE)]


def blueprint(*, library: bool = True, study: bool = False) -> rrb.Blueprint:
    """A 2-D view of the swimmers (and one of the library) beside the time series; with
    ``study`` the divergence study's: the episodes, their events (start, target jumps,
    divergence), the torques, the nearest-neighbour index and the distance to the target."""
    if study:
        return rrb.Blueprint(rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="/world", name="episodes"),
                         rrb.TextLogView(origin="/events", name="events"), row_shares=[3, 1]),
            rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/plots/{p}", name=p.replace("_", " "))
                           for p in STUDY_PLOTS)),
            column_shares=[3, 2]), rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)
    spatial = [rrb.Spatial2DView(origin="/world", name="swimmers")]
    if library:
        spatial.append(rrb.Spatial2DView(origin="/library", name="library trajectories"))
    plots = [rrb.TimeSeriesView(origin=f"/plots/{p}", name=p.replace("_", " "))
             for p in PLOTS]
    parts = [rrb.Vertical(*spatial, row_shares=[3, 2][: len(spatial)]), rrb.Vertical(*plots)]
    if library:
        parts.append(rrb.Vertical(
            rrb.TimeSeriesView(origin="/library_plots/V0", name="library V0"),
            rrb.TimeSeriesView(origin="/library_plots/sweeps", name="DDP sweeps per step"),
        ))
    return rrb.Blueprint(rrb.Horizontal(*parts, column_shares=[3, 2, 2][: len(parts)]),
                         rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)


@contextlib.contextmanager
def recording(path: str | os.PathLike, *, application_id: str = "rhddp",
              recording_id: str | None = None,
              default_blueprint: rrb.Blueprint | None = None) -> Iterator[rr.RecordingStream]:
    """A recording saved to ``path`` (``.rrd``): written to a temporary file, renamed at the end.

    No viewer is spawned; the blueprint is stored in the file.
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(application_id, recording_id=recording_id)
        rec.save(tmp, default_blueprint=default_blueprint)
        rec.set_log_time_enabled(False)
        try:
            yield rec
        finally:
            rec.flush()
            rec.disconnect()


def _index(steps: np.ndarray, dt: float) -> list[rr.TimeColumn]:
    return [rr.TimeColumn("step", sequence=steps),
            rr.TimeColumn("time", duration=steps.astype(np.float64) * dt)]


def _scalars(rec: rr.RecordingStream, path: str, index: list[rr.TimeColumn],
             values: np.ndarray, names: Sequence[str] | None = None) -> None:
    if names is not None:
        rec.log(path, rr.SeriesLines(names=list(names)), static=True)
    rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(scalars=values))


def log_episodes(
    rec: rr.RecordingStream,
    *,
    joints: np.ndarray,
    targets: np.ndarray,
    torque: np.ndarray,
    angular_velocity: np.ndarray,
    reward: np.ndarray,
    value: np.ndarray,
    nn_index: np.ndarray,
    alive: np.ndarray,
    dt: float,
    reach_radius: float = 0.3,
    trail_steps: int = 100,
    episode_ids: Sequence[int] | None = None,
    reasons: Sequence[str] | None = None,
) -> None:
    """Log ``E`` closed-loop episodes of ``T`` steps, and their events on ``/events/e``: the
    start, each target jump, the divergence (``reasons[e]`` names it).

    Args:
        joints: ``(E, T+1, d+1, 2)`` link end points, the nose first.
        targets: ``(E, T, 2)``; torque ``(E, T, m)``; angular_velocity ``(E, T, d)``;
            reward, value ``(E, T)``; nn_index ``(E, T)`` int; alive ``(E, T)`` bool.
        dt: control period (s), for the ``time`` timeline.
        episode_ids: the episodes' numbers in the run (their entity names; default 0 … E−1).
    """
    E = joints.shape[0]
    ids = list(range(E)) if episode_ids is None else [int(i) for i in episode_ids]
    m, d = torque.shape[-1], angular_velocity.shape[-1]
    noses = joints[:, :, 0]
    distance = np.linalg.norm(targets - noses[:, :-1], axis=-1)  # as the steps table
    for e in range(E):
        tag = f"{ids[e]:03d}"
        live = np.flatnonzero(alive[e])
        _events(rec, tag, targets[e], alive[e], dt, None if reasons is None else reasons[e])
        # drawn up to the state after the last live action (a diverged swimmer is frozen)
        frames = np.arange(live[-1] + 2 if len(live) else 1)
        index = _index(frames, dt)
        c = np.tile(np.append(color(e), 255).astype(np.uint8), (len(frames), 1))
        rec.send_columns(f"/world/{tag}/swimmer", indexes=index, columns=rr.LineStrips2D.columns(
            strips=list(joints[e, frames]), colors=c, radii=np.full(len(frames), 0.04)))
        rec.send_columns(f"/world/{tag}/nose", indexes=index, columns=rr.Points2D.columns(
            positions=noses[e, frames], colors=c, radii=np.full(len(frames), 0.07)))
        trail = [noses[e, max(0, t - trail_steps): t + 1] for t in frames]
        rec.send_columns(f"/world/{tag}/trail", indexes=index, columns=rr.LineStrips2D.columns(
            strips=trail, colors=c, radii=np.full(len(frames), 0.015)))
        steps = np.arange(targets.shape[1])
        tindex = _index(steps, dt)
        rec.send_columns(f"/world/{tag}/target", indexes=tindex, columns=rr.Ellipses2D.columns(
            centers=targets[e], half_sizes=np.full((len(steps), 2), reach_radius),
            colors=np.tile(np.append(color(e), 255).astype(np.uint8), (len(steps), 1))))
        if not len(live):
            continue
        lindex = _index(live, dt)
        _scalars(rec, f"/plots/torque/{tag}", lindex, torque[e, live],
                 [f"e{tag} tau{j + 1}" for j in range(m)])
        _scalars(rec, f"/plots/angular_velocity/{tag}", lindex, angular_velocity[e, live],
                 [f"e{tag} w{j + 1}" for j in range(d)])
        for name, series in (("reward", reward), ("value", value), ("distance", distance)):
            _scalars(rec, f"/plots/{name}/{tag}", lindex, series[e, live], [f"e{tag}"])
        _scalars(rec, f"/plots/nn_index/{tag}", lindex, nn_index[e, live].astype(np.float64),
                 [f"e{tag}"])


def _events(rec: rr.RecordingStream, tag: str, targets: np.ndarray, alive: np.ndarray,
            dt: float, reason: str | None) -> None:
    """``/events/<tag>``: the episode's start, target jumps and divergence as text lines."""
    jumps = np.flatnonzero(np.any(targets[1:] != targets[:-1], axis=-1)) + 1
    steps, lines, levels = [0], [f"episode {tag}: start, target at "
                                 f"({targets[0, 0]:.2f}, {targets[0, 1]:.2f})"], ["INFO"]
    for t in jumps:
        steps.append(int(t))
        lines.append(f"episode {tag}: target jumped to ({targets[t, 0]:.2f}, "
                     f"{targets[t, 1]:.2f})")
        levels.append("INFO")
    dead = np.flatnonzero(~alive)
    if dead.size:
        steps.append(int(dead[0]))
        lines.append(f"episode {tag}: diverged" + (f" ({reason})" if reason else ""))
        levels.append("ERROR")
    order = np.argsort(steps, kind="stable")
    rec.send_columns(f"/events/{tag}", indexes=_index(np.asarray(steps)[order], dt),
                     columns=rr.TextLog.columns(text=[lines[i] for i in order],
                                                level=[levels[i] for i in order]))


def log_library(
    rec: rr.RecordingStream,
    *,
    joints: np.ndarray,
    targets: np.ndarray,
    V0: np.ndarray,
    sweeps: np.ndarray,
    dt: float,
) -> None:
    """Log the library's ``L`` receding-horizon trajectories of ``T`` steps, on the timelines
    ``receding_step``, ``step`` and ``time`` (``dt`` s per receding step).

    Args:
        joints: ``(L, T+1, d+1, 2)`` link end points along each run (nose first).
        targets: ``(L, 2)`` each run's target; V0, sweeps: ``(L, T)`` the kept value and the
            DDP iterations at each receding step. The stored points are ``joints[:, :T]``.
        dt: control period (s).
    """
    L, T1 = joints.shape[:2]
    steps = np.arange(T1)
    # the same time columns for every run: the trajectory's points, and its steps (V0, sweeps)
    points, kept = ([rr.TimeColumn("receding_step", sequence=s), *_index(s, dt)]
                    for s in (steps, steps[:-1]))
    for k in range(L):
        tag = f"{k:03d}"
        c = np.append(color(k), 255).astype(np.uint8)
        rec.send_columns(f"/library/{tag}/swimmer", indexes=points,
                         columns=rr.LineStrips2D.columns(strips=list(joints[k]),
                                                         colors=np.tile(c, (T1, 1))))
        rec.log(f"/library/{tag}/nose_path", rr.LineStrips2D([joints[k, :, 0]], colors=[c],
                                                             radii=[0.02]), static=True)
        rec.log(f"/library/{tag}/target", rr.Ellipses2D(centers=[targets[k]],
                                                         half_sizes=[[0.3, 0.3]], colors=[c]),
                static=True)
        rec.log(f"/library_plots/V0/{tag}", rr.SeriesLines(names=[f"traj {k}"]), static=True)
        rec.send_columns(f"/library_plots/V0/{tag}", indexes=kept,
                         columns=rr.Scalars.columns(scalars=V0[k]))
        rec.log(f"/library_plots/sweeps/{tag}", rr.SeriesLines(names=[f"traj {k}"]), static=True)
        rec.send_columns(f"/library_plots/sweeps/{tag}", indexes=kept,
                         columns=rr.Scalars.columns(scalars=sweeps[k].astype(np.float64)))
    stored = joints[:, :-1, 0].reshape(-1, 2)
    colors = np.repeat(np.stack([np.append(color(k), 255) for k in range(L)]).astype(np.uint8),
                       T1 - 1, axis=0)
    rec.log("/library/stored", rr.Points2D(stored, colors=colors, radii=0.03), static=True)
