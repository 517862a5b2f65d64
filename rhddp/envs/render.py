"""Drawing the swimmer and its target into an RGB array (numpy only), and a matplotlib viewer.

The rasterizer covers the frame's pixels with anti-aliased capsules (one per link), a disk
at the nose and a ring around the target whose radius is the success radius (paper Fig. 2a
draws a ring-shaped target). A faint 1 m grid shows the motion. The camera is fixed per
episode (:func:`episode_camera`), so consecutive frames make a steady video.

Shapes: ``joints (d+1, 2)`` chain points, nose first (:meth:`rhddp.swimmer.Swimmer.joints`);
``target (2,)``; frames ``(height, width, 3)`` uint8.
"""

from __future__ import annotations

import numpy as np

BACKGROUND = np.array([236.0, 243.0, 250.0])
GRID = np.array([214.0, 225.0, 238.0])
BODY = np.array([38.0, 70.0, 120.0])
NOSE = np.array([214.0, 60.0, 50.0])
TARGET = np.array([40.0, 160.0, 80.0])


def episode_camera(nose: np.ndarray, target: np.ndarray, body_length: float):
    """Centre ``(2,)`` and half-extent (m) of a view showing the start swimmer and target."""
    centre = 0.5 * (nose + target)
    half = 0.5 * float(np.linalg.norm(target - nose)) + body_length + 0.5
    return centre, half


def _coverage(dist_px: np.ndarray, radius_px: float) -> np.ndarray:
    """Anti-aliased coverage of pixels at distance ``dist_px`` from a shape of that radius."""
    return np.clip(radius_px - dist_px + 0.5, 0.0, 1.0)


def draw(
    joints: np.ndarray,
    target: np.ndarray,
    centre: np.ndarray,
    half: float,
    size: tuple[int, int] = (480, 480),
    *,
    ring_radius: float = 0.3,
    body_radius: float = 0.07,
) -> np.ndarray:
    """One frame ``(height, width, 3)`` uint8 of a swimmer and its target.

    Args:
        joints: (d+1, 2) chain points, nose first, in metres.
        target: (2,) target position.
        centre, half: the camera: world point at the frame's centre and the half-extent
            (m) of the frame's shorter side.
        size: ``(width, height)`` in pixels.
        ring_radius: target ring radius (m); body_radius: link half-thickness (m).
    """
    width, height = int(size[0]), int(size[1])
    scale = 0.5 * min(width, height) / half  # px per metre
    cols = np.arange(width) + 0.5
    rows = np.arange(height) + 0.5
    # pixel -> world: x grows to the right, y upwards
    wx = centre[0] + (cols - 0.5 * width) / scale
    wy = centre[1] - (rows - 0.5 * height) / scale
    img = np.broadcast_to(BACKGROUND, (height, width, 3)).copy()

    # 1 m grid, one pixel wide
    gx = _coverage(np.abs(wx - np.round(wx)) * scale, 0.5)
    gy = _coverage(np.abs(wy - np.round(wy)) * scale, 0.5)
    g = np.maximum(gx[None, :], gy[:, None])[..., None]
    img += g * (GRID - img)

    def paint(color: np.ndarray, pts: np.ndarray, dist_fn, reach: float) -> None:
        """Blend ``color`` where ``dist_fn(px, py)`` (px) is covered, inside a bounding box."""
        lo = (pts.min(0) - reach - 1.0 / scale)
        hi = (pts.max(0) + reach + 1.0 / scale)
        c0, c1 = np.searchsorted(wx, [lo[0], hi[0]])
        r0, r1 = np.searchsorted(-wy, [-hi[1], -lo[1]])
        if c0 >= c1 or r0 >= r1:
            return
        px, py = np.meshgrid(wx[c0:c1], wy[r0:r1])
        a = dist_fn(px, py)[..., None]
        region = img[r0:r1, c0:c1]
        region += a * (color - region)

    # target: ring and a small centre dot
    tx, ty = float(target[0]), float(target[1])

    def ring(px, py):
        rad = np.hypot(px - tx, py - ty) * scale
        ring_cov = _coverage(np.abs(rad - ring_radius * scale), 1.2)
        return np.maximum(ring_cov, _coverage(rad, max(2.0, 0.04 * scale)))

    paint(TARGET, target[None, :], ring, ring_radius)

    # body: capsules around each link
    p0, p1 = joints[:-1], joints[1:]
    seg = p1 - p0
    seg_len2 = np.maximum((seg * seg).sum(-1), 1e-12)
    r_px = max(1.5, body_radius * scale)

    def body(px, py):
        best = np.full(px.shape, np.inf)
        for a, s, l2 in zip(p0, seg, seg_len2, strict=True):
            dx, dy = px - a[0], py - a[1]
            h = np.clip((dx * s[0] + dy * s[1]) / l2, 0.0, 1.0)
            best = np.minimum(best, np.hypot(dx - h * s[0], dy - h * s[1]))
        return _coverage(best * scale, r_px)

    paint(BODY, joints, body, body_radius)
    nx, ny = float(joints[0, 0]), float(joints[0, 1])
    paint(NOSE, joints[:1], lambda px, py: _coverage(np.hypot(px - nx, py - ny) * scale,
                                                     2.0 * r_px), 2.0 * body_radius)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


class HumanViewer:
    """Shows frames in a matplotlib window (``render_mode="human"``); imports it lazily."""

    def __init__(self, fps: float) -> None:
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:  # pragma: no cover - matplotlib is in the envs extra
            raise ImportError(
                "render_mode='human' needs matplotlib: pip install 'rhddp[envs]'"
            ) from exc
        self._plt = plt
        self._fps = float(fps)
        self._fig = None
        self._image = None

    def show(self, frame: np.ndarray) -> None:
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig, ax = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
            ax.set_axis_off()
            self._fig.subplots_adjust(0, 0, 1, 1)
            self._image = ax.imshow(frame)
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._fig.canvas.draw_idle()
        self._fig.canvas.flush_events()
        plt.pause(1.0 / self._fps)

    def close(self) -> None:
        if self._fig is not None:
            self._plt.close(self._fig)
            self._fig = None
