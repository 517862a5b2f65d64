"""A small demo: a swimmer under a fixed travelling-wave torque pattern; prints its swim distance.

``python -m rhddp.demo [n_links] [seconds]``
"""

from __future__ import annotations

import math
import sys

import torch

from rhddp.swimmer import Swimmer


def swim(n_links: int = 5, seconds: float = 10.0, amplitude: float = 1.0, period: float = 1.5):
    """Simulate a straight swimmer at rest under ``τ_j = A sin(2π t / T − 2π j / d)``.

    Returns the distance travelled by the nose and the final state.
    """
    sw = Swimmer(n_links)
    x = sw.straight_state()
    start = sw.nose(x)
    steps = round(seconds / sw.dt)
    phase = torch.arange(sw.action_dim, dtype=sw.dtype) * (2 * math.pi / n_links)
    for k in range(steps):
        u = amplitude * torch.sin(2 * math.pi * k * sw.dt / period - phase)
        x = sw.step(x, u)
    return float(torch.linalg.vector_norm(sw.nose(x) - start)), x


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    n_links = int(argv[0]) if argv else 5
    seconds = float(argv[1]) if len(argv) > 1 else 10.0
    distance, _ = swim(n_links, seconds)
    print(f"{n_links}-link swimmer, travelling-wave torques for {seconds:g} s: "
          f"the nose swam {distance:.3f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
