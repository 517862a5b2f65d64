"""The real-time interaction (issue 7): the toolkit-free session (``rhddp.interact``) driven
by the app's mouse and key bindings with synthetic events, the same through matplotlib's own
event objects on an Agg figure, the Hydra entry point (``experiments.interact``) headless, and
a real Tk window under Xvfb driven by xdotool.

Ground truth for "the swimmer follows the target": the session's closed loop reproduces
:func:`rhddp.simulate.simulate` step for step with the same controller and target.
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
from matplotlib.backend_bases import KeyEvent, MouseButton, MouseEvent  # noqa: E402

from experiments.interact.bindings import KEYS, SPEEDS, Bindings  # noqa: E402
from experiments.interact.camera import Camera  # noqa: E402
from rhddp.controller import Control, LibraryController, Limits  # noqa: E402
from rhddp.interact import InteractionSession, check_step  # noqa: E402
from rhddp.receding import MPCController, RecedingSettings, build_library  # noqa: E402
from rhddp.simulate import Divergence, DivergenceBounds, FixedTargets, simulate  # noqa: E402
from rhddp.swimmer import Swimmer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TARGET_RGB = np.array([214, 39, 40])  # experiments.interact.view.TARGET
SWIMMER_RGB = np.array([31, 119, 180])  # experiments.interact.view.SWIMMER


class Constant:
    """A controller that always returns ``value`` (NaN for a diverging one); counts resets."""

    def __init__(self, m: int, value: float = 0.0) -> None:
        self.m, self.value, self.resets, self.calls = m, value, 0, 0

    def __call__(self, z: torch.Tensor) -> Control:
        self.calls += 1
        return Control(u=torch.full((z.shape[0], self.m), self.value, dtype=z.dtype),
                       index=torch.full((z.shape[0],), -1, dtype=torch.long))

    def reset(self) -> None:
        self.resets += 1


@pytest.fixture(scope="module")
def swimmer() -> Swimmer:
    return Swimmer(3)


@pytest.fixture(scope="module")
def library(swimmer):
    """A one-trajectory 3-link library (straight start, target 5 m ahead): ~10 s to build."""
    torch.set_num_threads(1)
    lib, _ = build_library(swimmer, 1, RecedingSettings(horizon=40, steps=120,
                                                        warm_iterations=1), seed=0)
    return lib


@pytest.fixture(scope="module")
def library_file(library, tmp_path_factory) -> Path:
    return library.save(tmp_path_factory.mktemp("lib") / "library.npz")


def session_with(swimmer, controllers, **kw) -> InteractionSession:
    return InteractionSession(swimmer, controllers, **kw)


def ahead(session, dx: float, dy: float) -> tuple[float, float]:
    """A world point offset ``(dx, dy)`` from the nose (the nose points along −x)."""
    n = session.swimmer.nose(session.x)
    return float(n[0]) + dx, float(n[1]) + dy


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
        time.sleep(0.3)
        st = json.loads(status.read_text())
        shot = tmp_path / "screen.xwd"
        subprocess.run([xwd, "-root", "-silent", "-display", display, "-out", str(shot)],
                       check=True, timeout=30)
        img = read_xwd(shot).astype(int)

        def near(p, rgb, r) -> int:
            x, y = screen(p)
            patch = img[max(y - r, 0): y + r + 1, max(x - r, 0): x + r + 1]
            return int((np.abs(patch - rgb).sum(-1) < 60).sum())

        assert near(st["target"], TARGET_RGB, 18) > 20, "no target ring at the dragged point"
        assert near(st["nose"], SWIMMER_RGB, 12) > 10, "no swimmer at its nose"
        xdo("key", "q")
        assert app.wait(timeout=30) == 0
    finally:
        if app is not None and app.poll() is None:
            app.kill()
            app.wait()
        server.terminate()
        server.wait(timeout=10)
