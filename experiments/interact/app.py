"""``run(cfg)``: the interaction app from a validated config to a closed window.

Picks the matplotlib backend first (no display fails in a second, not after a library
build), builds the session (:mod:`experiments.interact.build`), opens the view, records
(:mod:`experiments.interact.recorder`) and writes the status file after every frame, and
returns the last frame's summary with the frame-time statistics.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from experiments.config import ConfigError
from experiments.interact.build import load_library, make_camera, make_session, make_swimmer
from experiments.interact.config import validate
from experiments.library_file import check_library_file

log = logging.getLogger(__name__)


def _output_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    try:
        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:  # not under @hydra.main (tests, the compose API)
        return Path.cwd()


def _resolve(path: str) -> Path:
    p = Path(path)
    return p if p.is_absolute() else _output_dir() / p


def _write_status(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


class InteractCallback(Callback):
    """Registered in ``conf/interact.yaml``: validates the config and checks ``library.file``
    before Hydra creates ``interact/<time>/`` (a bad value or file leaves nothing behind)."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            spec = validate(config)
            if spec.library.file:
                check_library_file(spec.library.file, spec.swimmer, spec.reward,
                                   key="library.file")
        except ConfigError as exc:
            raise SystemExit(f"error: {exc}") from None


def run(cfg: DictConfig) -> dict[str, Any]:
    """Open the window (or, headless, draw ``max_frames`` frames); return a summary."""
    spec = validate(cfg)
    import matplotlib.pyplot as plt

    try:  # before the library is built: no display should fail in a second, not a minute
        plt.switch_backend(spec.view.backend)
    except ImportError as exc:
        raise ConfigError(f"cannot use view.backend={spec.view.backend} ({exc}); without a "
                          "display pass view.backend=Agg max_frames=N, or run under "
                          "xvfb-run") from exc
    import torch

    torch.set_num_threads(spec.threads)
    swimmer = make_swimmer(spec)
    session = make_session(spec, swimmer, load_library(spec, swimmer))

    from experiments.interact.view import InteractView

    recorder = rec = None
    if spec.record:
        from experiments.interact import recorder as rerun_recorder

        record_path = _resolve(spec.record)
        rec = rerun_recorder.open_recording(record_path)
        recorder = rerun_recorder.SessionRecorder(rec, target_radius=spec.view.target_radius)
    status = _resolve(spec.status_file) if spec.status_file else None

    def on_frame(frame, view) -> None:
        if recorder is not None:
            recorder.log(frame)
        if status is not None:
            _write_status(status, {"frame": view.frames, **frame.as_dict(),
                                   **view.geometry()})

    try:
        view = InteractView(session, camera=make_camera(spec, session),
                            figsize=(spec.view.width, spec.view.height), dpi=spec.view.dpi,
                            target_radius=spec.view.target_radius, on_frame=on_frame,
                            max_frames=spec.max_frames)
    except Exception as exc:
        if type(exc).__name__ == "TclError":
            raise ConfigError(f"cannot open a window with view.backend={spec.view.backend} "
                              f"({exc}); without a display pass view.backend=Agg "
                              "max_frames=N") from exc
        raise
    try:
        view.run()
    finally:
        if spec.save_figure:
            view.savefig(_resolve(spec.save_figure))
        if rec is not None:
            rerun_recorder.close_recording(rec)
    f = view.last
    stats = view.frame_stats()
    log.info("%d frames, %.1f s simulated; frame time median %.1f ms, p95 %.1f ms, max %.1f "
             "ms (budget %.0f ms)", stats["frames"], f.t, 1e3 * stats["median"],
             1e3 * stats["p95"], 1e3 * stats["max"], 1e3 * swimmer.dt)
    if spec.record:
        log.info("recording: %s (view it with: rerun %s)", record_path, record_path)
    return {**f.as_dict(), "view": view.world_box(), "frame_time": stats}
