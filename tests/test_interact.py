"""The real-time interaction app (issue 7): the camera, the view through matplotlib's own
event objects on an Agg figure, the Hydra entry point (``experiments.interact``) headless, and
a real Tk window under Xvfb driven by xdotool. The toolkit-free session (``rhddp.interact``)
is tested in ``test_interact_session.py``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from interact_fixtures import Constant, ahead, session_with  # noqa: E402
from matplotlib.backend_bases import KeyEvent, MouseButton, MouseEvent  # noqa: E402

from experiments.interact.camera import Camera  # noqa: E402
from rhddp.controller import LibraryController  # noqa: E402

pytest_plugins = ["interact_fixtures"]

ROOT = Path(__file__).resolve().parents[1]
TARGET_RGB = np.array([214, 39, 40])  # experiments.interact.view.TARGET
SWIMMER_RGB = np.array([31, 119, 180])  # experiments.interact.view.SWIMMER


@pytest.fixture(scope="module")
def library_file(library, tmp_path_factory) -> Path:
    return library.save(tmp_path_factory.mktemp("lib") / "library.npz")


# ---------------------------------------------------------------------- the camera
def test_camera_pans_in_steps_only_near_the_edges():
    cam = Camera(centre=np.zeros(2), half_width=8.0, half_height=6.0, margin=0.25,
                 pan_step=0.25)
    cam.follow(np.array([[5.0, 0.0], [5.9, 4.4]]))
    assert cam.centre.tolist() == [0.0, 0.0]  # inside the inner box (6 x 4.5)
    cam.follow(np.array([[6.5, 0.0]]))
    assert cam.centre.tolist() == [2.0, 0.0]  # 0.5 m past the edge: one 2 m step
    cam.follow(np.array([[-10.0, -7.0]]))
    assert cam.centre.tolist() == [-4.0, -3.0]  # 6 m (three steps) left, 2.5 m (two) down
    assert cam.limits == ((-12.0, 4.0), (-9.0, 3.0))


# ---------------------------------------------------------------------- matplotlib events
@pytest.fixture
def view(swimmer, library):
    import matplotlib.pyplot as plt

    from experiments.interact.view import InteractView

    s = session_with(swimmer, {"library": LibraryController(library), "zero": Constant(2)})
    v = InteractView(s)
    v.frame(paced=False)  # a full draw: the axes' transform is final
    yield v
    plt.close("all")


def mouse(view, name: str, x: float, y: float, button=MouseButton.LEFT):
    px, py = view.to_pixels(x, y)
    ev = MouseEvent(name, view.fig.canvas, px, py, button=button)
    view.fig.canvas.callbacks.process(name, ev)
    return ev


def key(view, k: str) -> None:
    view.fig.canvas.callbacks.process("key_press_event",
                                      KeyEvent("key_press_event", view.fig.canvas, k))


def pixels_near(view, x: float, y: float, rgb: np.ndarray, radius_px: int) -> int:
    """Pixels within ``radius_px`` of the world point ``(x, y)`` close to colour ``rgb``."""
    img = np.asarray(view.fig.canvas.buffer_rgba())[..., :3].astype(int)
    h = img.shape[0]
    px, py = view.to_pixels(x, y)
    r, c = int(round(h - py)), int(round(px))
    patch = img[max(r - radius_px, 0): r + radius_px + 1, max(c - radius_px, 0): c + radius_px + 1]
    return int((np.abs(patch - rgb).sum(-1) < 60).sum())


def test_matplotlib_events_drive_the_session(view):
    s = view.session
    start = ahead(s, -1.0, 0.0)
    path = [ahead(s, -1.0 - 0.8 * k, 0.4 * k) for k in range(1, 6)]
    mouse(view, "motion_notify_event", *start)  # no button: the target stays
    assert torch.equal(s.target, s.target0)
    mouse(view, "button_press_event", *start, button=MouseButton.RIGHT)
    assert torch.equal(s.target, s.target0) and not view.bindings.dragging
    mouse(view, "button_press_event", *start)
    assert view.bindings.dragging
    np.testing.assert_allclose(s.target.numpy(), start, atol=1e-9)
    for p in path:
        mouse(view, "motion_notify_event", *p)
        np.testing.assert_allclose(s.target.numpy(), p, atol=1e-9)
    mouse(view, "button_release_event", *path[-1])
    assert not view.bindings.dragging
    d0 = s.distance()
    frames = [view.frame(paced=False) for _ in range(50)]
    d = [f.distance for f in frames]
    assert d[-1] < d0 - 0.8 and d[-1] < d[25] < d[0]
    # the canvas shows the ring at the target and the swimmer at its nose
    f = frames[-1]
    assert pixels_near(view, *f.target, TARGET_RGB, 16) > 20
    assert pixels_near(view, *f.nose, SWIMMER_RGB, 10) > 10


def test_matplotlib_keys_reach_the_session_not_the_default_handler(view):
    s = view.session
    key(view, "l")  # matplotlib's default binds l to a log y-axis
    assert s.limits_on and view.ax.get_yscale() == "linear"
    key(view, "m")
    assert s.mode == "zero"
    key(view, " ")
    assert s.paused
    f = view.frame(paced=False)
    assert f.paused and f.steps == 0 and "paused" in view.text.get_text()
    assert "limits on" in view.text.get_text() and "controller zero" in view.text.get_text()
    key(view, "q")
    assert view.closed


def test_divergence_shows_on_the_canvas(view):
    s = view.session
    s.controllers["zero"].value = math.nan
    key(view, "m")
    f = view.frame(paced=False)
    assert f.diverged and "DIVERGED" in view.text.get_text()
    from experiments.interact.view import DIVERGED

    assert view.body.get_color() == DIVERGED


# ---------------------------------------------------------------------- the entry point
def compose(*overrides: str):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    import experiments.interact  # noqa: F401  (registers the schema)

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return hydra_compose("interact", overrides=list(overrides))


def test_config_defaults_and_typos():
    from experiments.config import ConfigError
    from experiments.interact import ControllerMode, validate

    spec = validate(compose())
    assert spec.swimmer.n_links == 3 and spec.controller == ControllerMode.library
    assert spec.library.file is None and spec.library.size == 1
    assert spec.swimmer.dt == 0.05 and not spec.limits.enabled
    spec = validate(compose("swimmer.n_links=5", "controller=mpc", "limits.enabled=true"))
    assert spec.swimmer.n_links == 5 and spec.controller == ControllerMode.mpc
    from hydra.errors import ConfigCompositionException

    for bad in ("controler=mpc", "controller=newton", "limits.on=true"):
        with pytest.raises(ConfigCompositionException):
            compose(bad)
    for bad in ("speed=3", "swimmer.n_links=11", "view.trail=0", "max_frames=0"):
        with pytest.raises(ConfigError):
            validate(compose(bad))


def test_no_display_is_a_clear_error(monkeypatch):
    import matplotlib.pyplot as plt

    from experiments.config import ConfigError
    from experiments.interact import run

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    try:
        with pytest.raises(ConfigError, match="view.backend=Agg max_frames"):
            run(compose("view.backend=TkAgg", "library.file=/nonexistent.npz"))
    finally:
        plt.switch_backend("Agg")


def test_headless_run_records_and_reports(library_file, tmp_path):
    import rerun.chunk as rrc

    from experiments.interact import run

    cfg = compose("view.backend=Agg", "max_frames=30", f"library.file={library_file}",
                  f"record={tmp_path / 'session.rrd'}", f"status_file={tmp_path / 's.json'}",
                  f"save_figure={tmp_path / 'last.png'}", f"out_dir={tmp_path}")
    summary = run(cfg)
    assert summary["step"] == 30 and summary["t"] == pytest.approx(1.5)
    assert summary["divergence"] == "NONE" and summary["distance"] < 5.0
    assert summary["frame_time"]["frames"] == 30
    status = json.loads((tmp_path / "s.json").read_text())
    assert status["frame"] == 30 and status["mode"] == "library"
    assert (tmp_path / "last.png").stat().st_size > 1000
    rows: dict[str, int] = {}
    reader = rrc.RrdReader(tmp_path / "session.rrd")
    for ch in reader.stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    assert rows["/world/swimmer"] == 30 and rows["/plots/distance"] == 30
    assert rows["/world/target"] == 30 and rows["/events"] >= 1


# ---------------------------------------------------------------------- a real window
def _need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        pytest.skip(f"{tool} is not installed (apt-get install xvfb xdotool x11-apps); "
                    "the real-window test needs Xvfb, xdotool and xwd")
    return path


def read_xwd(path: Path) -> np.ndarray:
    """An ``xwd`` screenshot (ZPixmap, TrueColor, 24/32 bits per pixel) -> ``(H, W, 3)`` uint8."""
    data = path.read_bytes()
    h = np.frombuffer(data[:100], dtype=">u4")
    header_size, fmt, width, height = int(h[0]), int(h[2]), int(h[4]), int(h[5])
    byte_order, bpp, bpl = int(h[7]), int(h[11]), int(h[12])
    masks, ncolors = (int(h[14]), int(h[15]), int(h[16])), int(h[19])
    assert fmt == 2 and bpp in (24, 32), f"unsupported xwd format {fmt} / {bpp} bpp"
    offset = header_size + 12 * ncolors
    raw = np.frombuffer(data, dtype=np.uint8, count=bpl * height, offset=offset)
    rows = raw.reshape(height, bpl)[:, : width * bpp // 8].reshape(height, width, bpp // 8)
    if byte_order == 0:  # LSBFirst
        rows = rows[..., ::-1]
    pix = np.zeros((height, width), dtype=np.uint32)
    for k in range(bpp // 8):
        pix = (pix << 8) | rows[..., k]
    out = []
    for m in masks:
        shift = (m & -m).bit_length() - 1
        out.append(((pix & m) >> shift).astype(np.uint8))
    return np.stack(out, -1)


@pytest.fixture(scope="module")
def x_tools() -> tuple[str, str, str]:
    """Xvfb, xdotool, xwd (skips before the library fixture is built if one is missing)."""
    return _need("Xvfb"), _need("xdotool"), _need("xwd")


def test_real_window_under_xvfb_drag_and_screenshot(x_tools, library_file, tmp_path):
    xvfb, xdotool, xwd = x_tools
    display_r, display_w = os.pipe()
    server = subprocess.Popen([xvfb, "-displayfd", str(display_w), "-screen", "0",
                               "1024x768x24", "-nolisten", "tcp"], pass_fds=(display_w,),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(display_w)
    app = None
    try:
        with os.fdopen(display_r) as fh:
            display = ":" + fh.readline().strip()
        env = {**os.environ, "DISPLAY": display, "OMP_WAIT_POLICY": "PASSIVE",
               "TQDM_DISABLE": "1", "PYTHONPATH": str(ROOT)}
        env.pop("MPLBACKEND", None)  # CI sets Agg; the app picks view.backend=TkAgg itself
        status = tmp_path / "status.json"
        log = (tmp_path / "app.log").open("w")
        app = subprocess.Popen(
            [sys.executable, "-m", "experiments.interact", "view.backend=TkAgg",
             f"library.file={library_file}", f"status_file={status}", "max_frames=3000",
             f"hydra.run.dir={tmp_path / 'run'}", f"out_dir={tmp_path}"],
            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)

        def xdo(*args: str) -> None:
            subprocess.run([xdotool, *args], env=env, check=True, timeout=30,
                           capture_output=True)

        def wait_for(pred, what: str, timeout: float = 60.0) -> dict:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                if app.poll() is not None:
                    pytest.fail(f"the app exited ({app.returncode}) while waiting for {what}: "
                                f"{(tmp_path / 'app.log').read_text()[-3000:]}")
                try:
                    st = json.loads(status.read_text())
                    if pred(st):
                        return st
                except (FileNotFoundError, json.JSONDecodeError):
                    pass
                time.sleep(0.05)
            pytest.fail(f"timed out waiting for {what}; log: "
                        f"{(tmp_path / 'app.log').read_text()[-3000:]}")

        st = wait_for(lambda st: st["frame"] >= 5 and st["screen_origin"] is not None,
                      "the window")

        def screen(p) -> tuple[int, int]:
            (x0, y0, x1, y1), (_, H) = st["axes_px"], st["canvas_px"]
            (a, b), (c, d) = st["xlim"], st["ylim"]
            px = x0 + (p[0] - a) / (b - a) * (x1 - x0)
            py = y0 + (p[1] - c) / (d - c) * (y1 - y0)
            ox, oy = st["screen_origin"]
            return round(ox + px), round(oy + H - py)

        nose = np.array(st["nose"])
        start, goal = np.array(st["target"]), nose + np.array([-3.0, 2.5])
        xs, ys = screen(start)
        xdo("mousemove", "--sync", str(xs), str(ys))
        xdo("mousedown", "1")
        for k in range(1, 11):
            xdo("mousemove", "--sync", *map(str, screen(start + k / 10 * (goal - start))))
            time.sleep(0.03)
        xdo("mouseup", "1")
        # the app's target is where the pointer went (within a pixel: 16 m / 736 px)
        st = wait_for(lambda s: np.linalg.norm(np.array(s["target"]) - goal) < 0.05,
                      "the target to follow the drag", timeout=20)
        d_drop = st["distance"]
        wid = subprocess.run([xdotool, "search", "--name", "rhddp interact"], env=env,
                             capture_output=True, text=True, timeout=30).stdout.split()
        assert wid, "no window named 'rhddp interact'"
        xdo("windowfocus", "--sync", wid[0])
        later = st["step"] + 30
        st = wait_for(lambda s: s["step"] >= later, "the swimmer to swim")
        assert st["distance"] < d_drop  # it heads for the new target
        xdo("key", "space")  # pause, so the screenshot matches the status
        st = wait_for(lambda s: s["paused"], "the pause key", timeout=20)
        shot = tmp_path / "screen.xwd"

        def near(img, p, rgb, r) -> int:
            x, y = screen(p)
            patch = img[max(y - r, 0): y + r + 1, max(x - r, 0): x + r + 1]
            return int((np.abs(patch - rgb).sum(-1) < 60).sum())

        # paused, the picture settles on the status's last frame; on a loaded machine the
        # canvas may be drawn a while after the status is written, so look again until then
        deadline = time.monotonic() + 15
        while True:
            time.sleep(0.3)
            st = json.loads(status.read_text())
            subprocess.run([xwd, "-root", "-silent", "-display", display, "-out", str(shot)],
                           check=True, timeout=30)
            img = read_xwd(shot).astype(int)
            ring, body = near(img, st["target"], TARGET_RGB, 18), near(img, st["nose"],
                                                                       SWIMMER_RGB, 12)
            if (ring > 20 and body > 10) or time.monotonic() > deadline:
                break
        assert ring > 20, "no target ring at the dragged point"
        assert body > 10, "no swimmer at its nose"
        xdo("key", "q")
        assert app.wait(timeout=30) == 0
    finally:
        if app is not None and app.poll() is None:
            app.kill()
            app.wait()
        server.terminate()
        server.wait(timeout=10)
