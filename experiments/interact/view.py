"""The matplotlib window of the real-time interaction: artists, events, the frame timer.

:class:`InteractView` draws an :class:`rhddp.interact.InteractionSession` in one axes (the
swimmer's links, its nose, the nose trail, the ring-shaped target and a text readout) and
wires matplotlib's own events to it with ``mpl_connect``: the left button's press / motion /
release and the keys go to the session's :class:`~experiments.interact.bindings.Bindings`.
The :class:`~experiments.interact.camera.Camera` follows the swimmer. A canvas timer fires
every control period; each frame ticks the session with the wall-clock time since the last
frame (so the simulation keeps real time even when frames come late), updates the artists
and draws the canvas. The next interval is shortened by the time the frame took, so frames
come at the control period whenever the work fits in it.

Drawing blits (matplotlib's "faster rendering by using blitting"): the moving artists are
``animated``; a full draw (the first, after a resize, or when the view pans) renders the
still background (axes, grid, tick labels, help line) once and keeps a copy of it, and each
frame restores that copy and draws only the moving artists over it. Rendering the tick
labels' text was most of a full draw's time. The readout's text is the costliest moving
artist (~100 glyphs), so it is re-rendered at most every ``text_every`` frames (at once when
the controller, limits, pause, speed or divergence change) and restored from a pixel copy in
between.

Works with any backend: ``TkAgg`` (or another interactive one) for a window, ``Agg`` for
tests and benchmarks, which call :meth:`InteractView.frame` themselves.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from matplotlib.backend_bases import MouseButton
from matplotlib.patches import Circle

from experiments.interact.bindings import Bindings
from experiments.interact.camera import Camera
from rhddp.interact import Frame, InteractionSession

SWIMMER = "#1f77b4"
DIVERGED = "#ff7f0e"
TARGET = "#d62728"
TRAIL = "#7f7f7f"
NOSE = "#000000"
TITLE = "rhddp interact"


class InteractView:
    """A figure showing ``session``; see the module docstring.

    Args:
        session: the interaction logic.
        camera: the visible world box (default: 16 m x 12 m centred between the nose and
            the target).
        figsize, dpi: the figure's size (inches) and resolution.
        target_radius: radius of the ring marking the target (m).
        on_frame: called with each drawn :class:`Frame` and the view (recording, status).
        max_frames: close the figure after this many frames (None: run until closed).
        text_every: re-render the readout every this many frames (see the module docstring).

    The view's :attr:`bindings` (:class:`~experiments.interact.bindings.Bindings`) receive
    its mouse and key events; :attr:`camera` follows the swimmer in :meth:`draw`.
    """

    def __init__(
        self,
        session: InteractionSession,
        *,
        camera: Camera | None = None,
        figsize: tuple[float, float] = (8.0, 6.0),
        dpi: float = 100.0,
        target_radius: float = 0.3,
        on_frame: Callable[[Frame, InteractView], None] | None = None,
        max_frames: int | None = None,
        text_every: int = 4,
    ) -> None:
        import matplotlib.pyplot as plt

        self.session = session
        self.bindings = Bindings(session)
        start = session.frame()
        self.camera = Camera.between(start.nose, start.target) if camera is None else camera
        self.on_frame = on_frame
        self.max_frames = max_frames
        self.period = session.swimmer.dt
        with plt.rc_context({"toolbar": "None"}):  # no pan/zoom modes fighting the drag
            self.fig = plt.figure(num=TITLE, figsize=figsize, dpi=dpi)
        self.fig.clear()
        self.ax = self.fig.add_axes((0.06, 0.06, 0.92, 0.92))
        ax = self.ax
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, color="#dddddd", linewidth=0.8)
        ax.set_axisbelow(True)
        self.trail_line, = ax.plot([], [], color=TRAIL, linewidth=1.2, alpha=0.8)
        self.body, = ax.plot([], [], color=SWIMMER, linewidth=4, marker="o", markersize=4,
                             solid_capstyle="round")
        self.nose_dot, = ax.plot([], [], "o", color=NOSE, markersize=6)
        self.ring = Circle((0.0, 0.0), target_radius, fill=False, edgecolor=TARGET,
                           linewidth=3)
        ax.add_patch(self.ring)
        self.text = ax.text(0.01, 0.99, "", transform=ax.transAxes, va="top", ha="left",
                            family="monospace", fontsize=9,
                            bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85,
                                  "edgecolor": "#cccccc"})
        self.moving = (self.trail_line, self.body, self.nose_dot, self.ring)
        self.animated = (*self.moving, self.text)
        for a in self.animated:
            a.set_animated(True)
        self.text_every = max(1, int(text_every))
        self._text_patch = None  # pixels of the rendered readout
        self._text_key = None  # what forces a re-render when it changes
        self._text_age = 0
        self._background = None
        self._view = None
        self._saving = False
        self.help = ax.text(0.99, 0.01, "drag: target   space: pause   r: reset   +/-: speed"
                            "   l: limits   m: controller   c: clear trail   q: quit",
                            transform=ax.transAxes, va="bottom", ha="right", fontsize=7,
                            color="#555555")
        canvas = self.fig.canvas
        manager = canvas.manager
        for attr in ("key_press_handler_id", "button_press_handler_id"):
            cid = getattr(manager, attr, None) if manager is not None else None
            if cid is not None:  # matplotlib's default keys (l: log scale, q: quit, ...)
                canvas.mpl_disconnect(cid)
        self._cids = [
            canvas.mpl_connect("button_press_event", self._on_press),
            canvas.mpl_connect("motion_notify_event", self._on_motion),
            canvas.mpl_connect("button_release_event", self._on_release),
            canvas.mpl_connect("key_press_event", self._on_key),
            canvas.mpl_connect("close_event", self._on_close),
            canvas.mpl_connect("draw_event", self._on_draw),
        ]
        self.frames = 0
        self.frame_times: list[float] = []
        self.closed = False
        self.last: Frame | None = None
        self._last_tick: float | None = None
        self.timer = canvas.new_timer(interval=max(1, round(1e3 * self.period)))
        self.timer.add_callback(self._on_timer)
        self.draw(start)

    # ------------------------------------------------------------------ events
    def _on_press(self, event) -> None:
        if event.inaxes is self.ax and event.button == MouseButton.LEFT:
            self.bindings.press(event.xdata, event.ydata)

    def _on_motion(self, event) -> None:
        if event.inaxes is self.ax:
            self.bindings.drag(event.xdata, event.ydata)

    def _on_release(self, event) -> None:
        if event.button == MouseButton.LEFT:
            self.bindings.release()

    def _on_key(self, event) -> None:
        if self.bindings.key(event.key) == "quit":
            self.close()

    def _on_close(self, event) -> None:
        self.closed = True
        self.timer.stop()

    def _on_draw(self, event) -> None:
        # a full draw (ours, or the toolkit's on resize / expose): keep the background
        if self._saving:
            return
        canvas = self.fig.canvas
        self._background = canvas.copy_from_bbox(self.fig.bbox)
        self._text_patch = None
        self._draw_animated()

    # ------------------------------------------------------------------ frames
    def frame(self, paced: bool = True) -> Frame:
        """One frame: tick the session, update the artists, render.

        paced: tick with the wall-clock time since the last frame (real time, for a window);
        False: one control period per frame whatever the wall clock says (headless runs,
        tests, benchmarks: deterministic).
        """
        start = time.perf_counter()
        elapsed = None if self._last_tick is None or not paced else start - self._last_tick
        self._last_tick = start
        f = self.session.tick(elapsed)
        self.draw(f)
        self.render()
        self.frames += 1
        self.frame_times.append(time.perf_counter() - start)
        if self.on_frame is not None:
            self.on_frame(f, self)
        if self.max_frames is not None and self.frames >= self.max_frames:
            self.close()
        return f

    def _on_timer(self) -> None:
        if self.closed:
            return
        self.frame()
        # frame pacing: the next frame one control period after this one started
        spent = self.frame_times[-1] if self.frame_times else 0.0
        self.timer.interval = max(1, round(1e3 * (self.period - spent)))

    def draw(self, f: Frame) -> None:
        """Update the artists from ``f`` and let the camera follow it (does not render)."""
        self.last = f
        self.camera.follow(f.joints)
        self.trail_line.set_data(f.trail[:, 0], f.trail[:, 1])
        self.body.set_data(f.joints[:, 0], f.joints[:, 1])
        self.body.set_color(DIVERGED if f.diverged else SWIMMER)
        self.nose_dot.set_data([f.nose[0]], [f.nose[1]])
        self.ring.center = (float(f.target[0]), float(f.target[1]))
        key = (f.mode, f.limits_on, f.paused, f.speed, f.divergence)
        self._text_age += 1
        if key != self._text_key or self._text_age >= self.text_every:
            self.text.set_text(f.readout())
            self.text.set_color(DIVERGED if f.diverged else "black")
            self._text_key, self._text_age = key, 0
            self._text_patch = None
        if self.camera.limits != self._view:
            (x0, x1), (y0, y1) = self._view = self.camera.limits
            self.ax.set_xlim(x0, x1)
            self.ax.set_ylim(y0, y1)
            self._background = None  # the background moved with the view

    def render(self) -> None:
        """Put the current artists on the canvas: blit over the kept background, or draw all."""
        canvas = self.fig.canvas
        if self._background is None:
            canvas.draw()  # -> _on_draw: new background, moving artists drawn and blitted
            return
        canvas.restore_region(self._background)
        self._draw_animated()

    def _draw_animated(self) -> None:
        canvas = self.fig.canvas
        for a in self.moving:
            self.fig.draw_artist(a)
        if self._text_patch is None:
            self.fig.draw_artist(self.text)
            box = self.text.get_bbox_patch().get_window_extent().padded(3)
            self._text_patch = canvas.copy_from_bbox(box)
        else:  # the readout box is drawn over the swimmer in either case
            canvas.restore_region(self._text_patch)
        canvas.blit(self.fig.bbox)

    def savefig(self, path) -> None:
        """Save the figure with the moving artists (savefig leaves animated artists out)."""
        self._saving = True
        for a in self.animated:
            a.set_animated(False)
        try:
            self.fig.savefig(path)
        finally:
            for a in self.animated:
                a.set_animated(True)
            self._saving = False
            self._background = None

    # ------------------------------------------------------------------ running
    def run(self) -> None:
        """Show the window and run matplotlib's event loop until it is closed.

        Non-interactive backends (Agg) have no event loop: there ``max_frames`` frames
        (required) are drawn one after another, one control period each.
        """
        import matplotlib.pyplot as plt

        if not self.fig.canvas.manager or _non_interactive():
            if self.max_frames is None:
                raise ValueError("a non-interactive backend needs max_frames")
            while not self.closed:
                self.frame(paced=False)
            return
        self.timer.start()
        self._focus()
        plt.show(block=True)

    def close(self) -> None:
        import matplotlib.pyplot as plt

        if not self.closed:
            self.closed = True
            self.timer.stop()
            plt.close(self.fig)

    def _focus(self) -> None:
        widget = getattr(self.fig.canvas, "get_tk_widget", None)
        if widget is not None:  # TkAgg: keys go to the canvas only when it has the focus
            widget().focus_set()

    # ------------------------------------------------------------------ geometry
    def geometry(self) -> dict:
        """Where the axes lie on the canvas and on the screen, for scripted input.

        ``axes_px``: the axes' box ``[x0, y0, x1, y1]`` in the canvas's physical pixels
        (origin bottom left); ``canvas_px``: the canvas's ``[width, height]`` in physical
        pixels (logical ones times the screen's device pixel ratio); ``screen_origin``: the
        canvas's top left corner on the screen (Tk only, else None); ``xlim``, ``ylim``: the
        data limits; ``view``: the camera's ``[[x_min, x_max], [y_min, y_max]]``.
        """
        canvas = self.fig.canvas
        w, h = canvas.get_width_height(physical=True)
        box = self.ax.get_window_extent()
        origin = None
        widget = getattr(canvas, "get_tk_widget", None)
        if widget is not None:
            tkw = widget()
            origin = [int(tkw.winfo_rootx()), int(tkw.winfo_rooty())]
        return {
            "axes_px": [float(box.x0), float(box.y0), float(box.x1), float(box.y1)],
            "canvas_px": [int(w), int(h)], "screen_origin": origin,
            "xlim": list(self.ax.get_xlim()), "ylim": list(self.ax.get_ylim()),
            "view": self.world_box(),
        }

    def world_box(self) -> list[list[float]]:
        """The camera's ``[[x_min, x_max], [y_min, y_max]]`` (m)."""
        return [list(v) for v in self.camera.limits]

    def to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """The canvas pixel (origin bottom left) of the world point ``(x, y)``."""
        px, py = self.ax.transData.transform((x, y))
        return float(px), float(py)

    def frame_stats(self) -> dict[str, float]:
        """Median, 95th percentile and max frame time (s), frames, over this view's frames."""
        t = np.asarray(self.frame_times[1:] or self.frame_times)  # the first one warms up
        if not len(t):
            return {"frames": 0, "median": math.nan, "p95": math.nan, "max": math.nan}
        return {"frames": int(len(self.frame_times)), "median": float(np.median(t)),
                "p95": float(np.percentile(t, 95)), "max": float(t.max())}


def _non_interactive() -> bool:
    import matplotlib

    return matplotlib.get_backend().lower() in ("agg", "pdf", "svg", "ps", "cairo", "template")
