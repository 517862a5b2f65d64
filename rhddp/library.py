"""Trajectory library: pooled local models, nearest-neighbour lookup, save/load (docs/design.md §5).

A library holds ``P`` local models in internal coordinates (docs/design.md §3), each
``(z_j, u_j, K_j)`` with its value model ``(V0_j, Vz_j, Vzz_j)`` and the id of the
trajectory it came from. The controller at internal state ``z`` picks the nearest stored
``z_j`` in the (optionally per-dimension scaled) Euclidean metric and applies
``u = u_j + K_j (z − z_j)`` (:mod:`rhddp.controller`).

Shapes: ``z: (P, nz)``, ``u: (P, m)``, ``K: (P, m, nz)``, ``V0: (P,)``, ``Vz: (P, nz)``,
``Vzz: (P, nz, nz)``, ``trajectory: (P,)`` int.

File format: one ``.npz`` archive (no pickles) with the arrays above, the metric scale, and
a JSON ``metadata`` entry: ``format_version``, ``coordinates`` ("internal"), the swimmer's
parameters, the reward weights, and anything the builder adds. :meth:`load` validates it.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rhddp.swimmer.coordinates import internal_dim

FORMAT_VERSION = 1
_ARRAYS = ("z", "u", "K", "V0", "Vz", "Vzz", "trajectory", "scale")
_BRUTE_FORCE_MAX = 2_000


def swimmer_metadata(swimmer, *, cx: float, cu: float) -> dict[str, Any]:
    """The parameters a library depends on: swimmer geometry, drag, dt, reward weights."""
    return {
        "n_links": swimmer.n_links,
        "link_length": [float(v) for v in swimmer.link_length],
        "link_mass": [float(v) for v in swimmer.link_mass],
        "kn": swimmer.kn,
        "kt": swimmer.kt,
        "dt": swimmer.dt,
        "cx": float(cx),
        "cu": float(cu),
    }


@dataclass
class TrajectoryLibrary:
    """Local linear controllers pooled from receding-horizon trajectories.

    Args:
        z: ``(P, nz)`` stored internal states.
        u: ``(P, m)`` stored controls.
        K: ``(P, m, nz)`` feedback gains.
        V0, Vz, Vzz: value model at each point (``(P,)``, ``(P, nz)``, ``(P, nz, nz)``);
            zeros if not given.
        trajectory: ``(P,)`` id of the trajectory each point came from.
        scale: ``(nz,)`` metric weights: distances are ``|scale * (z − z_j)|``.
        metadata: see :func:`swimmer_metadata`; must contain ``n_links``.
    """

    z: torch.Tensor
    u: torch.Tensor
    K: torch.Tensor
    V0: torch.Tensor | None = None
    Vz: torch.Tensor | None = None
    Vzz: torch.Tensor | None = None
    trajectory: torch.Tensor | None = None
    scale: torch.Tensor | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        z = self.z
        if z.ndim != 2:
            raise ValueError(f"z must have shape (P, nz), got {tuple(z.shape)}")
        P, nz = z.shape
        if "n_links" not in self.metadata:
            raise ValueError("library metadata must contain 'n_links'")
        d = int(self.metadata["n_links"])
        if nz != internal_dim(d):
            raise ValueError(f"z has {nz} columns, but a {d}-link internal state has "
                             f"{internal_dim(d)}")
        m = d - 1
        if self.V0 is None:
            self.V0 = z.new_zeros(P)
        if self.Vz is None:
            self.Vz = z.new_zeros(P, nz)
        if self.Vzz is None:
            self.Vzz = z.new_zeros(P, nz, nz)
        if self.trajectory is None:
            self.trajectory = torch.zeros(P, dtype=torch.long)
        if self.scale is None:
            self.scale = z.new_ones(nz)
        expected = {
            "u": (P, m), "K": (P, m, nz), "V0": (P,), "Vz": (P, nz), "Vzz": (P, nz, nz),
            "trajectory": (P,), "scale": (nz,),
        }
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if got != shape:
                raise ValueError(f"library field {name} must have shape {shape}, got {got}")
        for name in ("z", "u", "K", "scale"):
            if not bool(torch.isfinite(getattr(self, name)).all()):
                raise ValueError(f"library field {name} contains NaN or inf")
        if bool((self.scale <= 0).any()):
            raise ValueError(f"library scale must be positive, got {self.scale.tolist()}")
        self.trajectory = self.trajectory.long()
        self._tree = None

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return self.z.shape[0]

    @property
    def n_links(self) -> int:
        return int(self.metadata["n_links"])

    @property
    def n_trajectories(self) -> int:
        return int(torch.unique(self.trajectory).numel()) if len(self) else 0

    def merge(self, other: TrajectoryLibrary) -> TrajectoryLibrary:
        """A new library with the points of both; ``other``'s trajectory ids are shifted."""
        self.check_compatible(other.metadata)
        if not torch.equal(self.scale, other.scale.to(self.scale.dtype)):
            raise ValueError("cannot merge libraries with different metric scales")
        shift = int(self.trajectory.max()) + 1 if len(self) else 0
        cat = lambda a, b: torch.cat((a, b.to(a.dtype)))  # noqa: E731
        return TrajectoryLibrary(
            z=cat(self.z, other.z), u=cat(self.u, other.u), K=cat(self.K, other.K),
            V0=cat(self.V0, other.V0), Vz=cat(self.Vz, other.Vz), Vzz=cat(self.Vzz, other.Vzz),
            trajectory=torch.cat((self.trajectory, other.trajectory + shift)),
            scale=self.scale.clone(), metadata=dict(self.metadata),
        )

    def subset(self, trajectories) -> TrajectoryLibrary:
        """The library restricted to the given trajectory ids."""
        keep = torch.isin(self.trajectory, torch.as_tensor(list(trajectories), dtype=torch.long))
        return TrajectoryLibrary(
            z=self.z[keep], u=self.u[keep], K=self.K[keep], V0=self.V0[keep], Vz=self.Vz[keep],
            Vzz=self.Vzz[keep], trajectory=self.trajectory[keep], scale=self.scale.clone(),
            metadata=dict(self.metadata),
        )

    def check_compatible(self, metadata: dict[str, Any]) -> None:
        """Raise ValueError if ``metadata`` describes a different swimmer or reward."""
        for key in ("n_links", "link_length", "link_mass", "kn", "kt", "dt", "cx", "cu"):
            if key in metadata and key in self.metadata:
                a, b = metadata[key], self.metadata[key]
                if not np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float)):
                    raise ValueError(
                        f"library was built for {key}={b!r}, but {key}={a!r} was requested"
                    )

    # ------------------------------------------------------------------ queries
    def nearest(self, zq: torch.Tensor, method: str = "auto") -> torch.Tensor:
        """Indices of the nearest stored points: ``zq (..., nz)`` -> ``(...,)`` long.

        method: ``"brute"`` (one batched distance computation), ``"kdtree"`` (scipy's
        cKDTree with sliding-midpoint splits, built once per library), or ``"auto"`` (brute
        for small libraries).
        Both are exact; ties resolve to the lower index in ``brute``.
        """
        if zq.shape[-1] != self.z.shape[1]:
            raise ValueError(
                f"query must have shape (..., {self.z.shape[1]}), got {tuple(zq.shape)}"
            )
        if len(self) == 0:
            raise ValueError("the library is empty")
        batch = zq.shape[:-1]
        q = zq.reshape(-1, zq.shape[-1]).to(self.z.dtype)
        if method == "auto":
            method = "brute" if len(self) <= _BRUTE_FORCE_MAX else "kdtree"
        if method == "brute":
            s = self.scale
            idx = torch.cdist(q * s, self.z * s).argmin(-1)
        elif method == "kdtree":
            tree = self._kdtree()
            qs = (q * self.scale).detach().cpu().numpy()
            # a second worker thread costs more than it saves below a few thousand queries
            workers = torch.get_num_threads() if len(qs) >= 4096 else 1
            _, idx = tree.query(qs, k=1, workers=workers)
            idx = torch.from_numpy(np.asarray(idx, dtype=np.int64))
        else:
            raise ValueError(f"method must be 'auto', 'brute' or 'kdtree', got {method!r}")
        return idx.reshape(batch)

    def _kdtree(self):
        if self._tree is None:
            from scipy.spatial import cKDTree

            # sliding-midpoint splits (balanced_tree=False): trajectory points are clustered
            # along curves, where median splits make poorer cells (faster queries on
            # trajectory-like libraries: docs/performance.md, benchmarks/bench_components.py);
            # the search stays exact (a tie between equidistant points may resolve to another index)
            self._tree = cKDTree((self.z * self.scale).detach().cpu().numpy(),
                                 balanced_tree=False)
        return self._tree

    # ------------------------------------------------------------------ I/O
    def save(self, path: str | os.PathLike) -> Path:
        """Write the library to ``path`` (``.npz``) atomically: temp file, then rename."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = dict(self.metadata, format_version=FORMAT_VERSION, coordinates="internal")
        arrays = {name: getattr(self, name).detach().cpu().numpy() for name in _ARRAYS}
        arrays["metadata"] = np.array(json.dumps(meta, sort_keys=True))
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **arrays)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        *,
        expect: dict[str, Any] | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> TrajectoryLibrary:
        """Read and validate a library file.

        Args:
            expect: metadata the caller needs (e.g. :func:`swimmer_metadata` of the swimmer
                it will control); a mismatch is a ValueError naming the field.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no library file at {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in (*_ARRAYS, "metadata") if k not in data.files]
                if missing:
                    raise ValueError(f"library file {path} lacks {missing}")
                arrays = {k: data[k] for k in _ARRAYS}
                meta = json.loads(str(data["metadata"]))
        except (zipfile.BadZipFile, EOFError, OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"library file {path} is corrupt or truncated: {exc}") from exc
        except ValueError as exc:
            if "lacks" in str(exc):
                raise
            raise ValueError(f"library file {path} is corrupt or truncated: {exc}") from exc
        version = meta.get("format_version")
        if version != FORMAT_VERSION:
            raise ValueError(
                f"library file {path} has format_version {version!r}; this rhddp reads "
                f"{FORMAT_VERSION}"
            )
        if meta.get("coordinates") != "internal":
            raise ValueError(f"library file {path} uses coordinates {meta.get('coordinates')!r}")
        tensors = {
            k: torch.from_numpy(v).to(torch.long if k == "trajectory" else dtype)
            for k, v in arrays.items()
        }
        lib = cls(**tensors, metadata=meta)
        if expect is not None:
            lib.check_compatible(expect)
        return lib
