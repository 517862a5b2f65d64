"""Every view of a recording's blueprint has data on the timeline the blueprint opens on.

A view whose entities are logged on another timeline only (the library's series once were, on
``receding_step``) opens empty in the Rerun viewer. The recordings here are written by the
pipeline's sink from small synthetic arrays; the check reads them back with
``rerun.chunk.RrdReader`` (no viewer).
"""

from __future__ import annotations

import numpy as np
import rerun.chunk as rrc

from experiments.sinks import rerun_sink as rs


def _write(path, *, library: bool, episodes: bool, study: bool = False) -> None:
    rng = np.random.default_rng(0)
    d, T, L, E = 3, 12, 2, 2
    with rs.recording(path, default_blueprint=rs.blueprint(library=library,
                                                           study=study)) as rec:
        if library:
            rs.log_library(rec, joints=rng.normal(size=(L, T + 1, d + 1, 2)),
                           targets=rng.normal(size=(L, 2)), V0=rng.normal(size=(L, T)),
                           sweeps=rng.integers(1, 4, size=(L, T)), dt=0.05)
        if episodes:
            alive = np.ones((E, T), bool)
            alive[1, 7:] = False  # a diverged episode
            targets = rng.normal(size=(E, T, 2))
            if study:  # a target that jumps once, at step 5
                targets = np.repeat(targets[:, :1], T, axis=1)
                targets[:, 5:] += 3.0
            rs.log_episodes(
                rec, joints=rng.normal(size=(E, T + 1, d + 1, 2)),
                targets=targets, torque=rng.normal(size=(E, T, d - 1)),
                angular_velocity=rng.normal(size=(E, T, d)), reward=rng.normal(size=(E, T)),
                value=rng.normal(size=(E, T)), nn_index=rng.integers(0, 9, size=(E, T)),
                alive=alive, dt=0.05, episode_ids=[4, 17] if study else None,
                reasons=["", "torque beyond the divergence bound"] if study else None)


def _views(reader: rrc.RrdReader) -> dict[str, str]:
    """``{view name: origin}`` of the recording's blueprint."""
    (bp,) = reader.blueprints()
    views: dict[str, str] = {}
    for ch in reader.stream(store=bp).to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:space_origin" in rb.column_names:
            names = (rb.column("ViewBlueprint:display_name").to_pylist()
                     if "ViewBlueprint:display_name" in rb.column_names else [None] * rb.num_rows)
            for name, origin in zip(names, rb.column("ViewBlueprint:space_origin").to_pylist(),
                                    strict=True):
                views[str((name or [origin])[0] if isinstance(name, list) else name or origin)] = \
                    origin[0] if isinstance(origin, list) else origin
    return views


def _timeline_rows(reader: rrc.RrdReader, timeline: str) -> dict[str, int]:
    """Rows per entity logged on ``timeline`` (static data excluded)."""
    rows: dict[str, int] = {}
    for ch in reader.stream().to_chunks():
        if not ch.is_static and timeline in ch.to_record_batch().column_names:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    return rows


def _empty_views(path) -> list[str]:
    reader = rrc.RrdReader(path)
    rows = _timeline_rows(reader, rs.TIMELINE)
    return [name for name, origin in _views(reader).items()
            if not any(e == origin or e.startswith(origin.rstrip("/") + "/") for e in rows)]


def test_the_blueprint_opens_on_the_time_timeline():
    assert rs.TIMELINE == "time"
    for library in (True, False):
        panel = rs.blueprint(library=library).time_panel
        assert panel is not None and panel.timeline == rs.TIMELINE


def test_every_view_of_a_library_and_episodes_recording_has_data_on_time(tmp_path):
    _write(tmp_path / "r.rrd", library=True, episodes=True)
    reader = rrc.RrdReader(tmp_path / "r.rrd")
    views = _views(reader)
    # the swimmers, the library, six series and the library's V0 and sweeps
    assert len(views) == 2 + len(rs.PLOTS) + 2, views
    assert _empty_views(tmp_path / "r.rrd") == []
    rows = _timeline_rows(reader, rs.TIMELINE)
    # the library's bodies and series are on it, one row per receding step
    assert rows["/library/000/swimmer"] == 13
    assert rows["/library_plots/V0/001"] == 12 and rows["/library_plots/sweeps/000"] == 12
    # and still on receding_step
    assert _timeline_rows(reader, "receding_step")["/library_plots/V0/000"] == 12


def test_a_recording_without_its_library_views_has_none_empty(tmp_path):
    _write(tmp_path / "e.rrd", library=False, episodes=True)
    assert _empty_views(tmp_path / "e.rrd") == []


def test_the_check_finds_an_empty_view(tmp_path):
    # the library's views without library data: the check must report them
    path = tmp_path / "y.rrd"
    rng = np.random.default_rng(1)
    with rs.recording(path, default_blueprint=rs.blueprint(library=True)) as rec:
        rs.log_episodes(
            rec, joints=rng.normal(size=(1, 6, 4, 2)), targets=rng.normal(size=(1, 5, 2)),
            torque=rng.normal(size=(1, 5, 2)), angular_velocity=rng.normal(size=(1, 5, 3)),
            reward=rng.normal(size=(1, 5)), value=rng.normal(size=(1, 5)),
            nn_index=np.zeros((1, 5), int), alive=np.ones((1, 5), bool), dt=0.05)
    assert set(_empty_views(path)) == {"library trajectories", "library V0",
                                       "DDP sweeps per step"}


def test_the_study_recording_has_its_views_and_every_one_has_data(tmp_path):
    """The divergence study's blueprint (evaluate.record=outcomes): the episodes, their
    events, torques, nearest-neighbour index, distance and angular velocities."""
    _write(tmp_path / "s.rrd", library=False, episodes=True, study=True)
    reader = rrc.RrdReader(tmp_path / "s.rrd")
    views = _views(reader)
    assert set(views) == {"episodes", "events", "torque", "nn index", "distance",
                          "angular velocity"}, views
    assert _empty_views(tmp_path / "s.rrd") == []
    rows = _timeline_rows(reader, rs.TIMELINE)
    # the episodes under their own numbers; events: the start, the jump at step 5 and, for
    # episode 17, its divergence at step 7
    assert "/world/017/swimmer" in rows and "/world/001/swimmer" not in rows
    assert rows["/events/017"] == 3 and rows["/events/004"] == 2
