"""Trajectory library: pooled local models, nearest-neighbour lookup, save/load (docs/design.md §5).

A library holds ``P`` local models in a system's stored coordinates (:mod:`rhddp.system`; the
swimmer's internal coordinates, docs/design.md §3), each
``(z_j, u_j, K_j)`` with its value model ``(V0_j, Vz_j, Vzz_j)`` and the id of the
trajectory it came from. The controller at stored state ``z`` picks the nearest stored
``z_j`` and applies ``u = u_j + K_j (z − z_j)`` (:mod:`rhddp.controller`).

Periodic coordinates (docs/design.md §5, "Relative angles are periodic"): an angle (the
swimmer's relative joint angles ``θ̂``, the cart-pole's pole angle) is stored unwrapped, but
the dynamics are 2π-periodic in it. The library's ``period (nz,)`` says which coordinates are
periodic (0 elsewhere): given, or from the metadata's ``period``, or, for a swimmer library
(metadata ``n_links``), 2π on ``REL_ANG`` (:func:`angle_period`). Under the ``"wrapped"``
metric every difference ``z − z_j`` (distance, policy, value prediction) takes those
coordinates modulo their period, into ``(−period/2, period/2]``: :func:`wrapped_difference`,
the one place it is done.

Metrics (:data:`METRICS`), chosen per query (:meth:`TrajectoryLibrary.nearest`) and per
controller:

- ``"folded"`` (default): the search of ``"wrapped"``; the policy's and the value model's
  ``dz`` are the wrapped difference *folded* (:func:`folded_difference`): unchanged up to
  :data:`FOLD_FROM` of a half turn, then falling linearly to 0 at a half turn. The wrapped
  policy ``u_j + K_j dz`` jumps by ``2π K_j`` where a relative angle is half a turn from the
  point's (``dz`` flips from +π to −π), and is largest there; the folded one is continuous
  and periodic in the state, and the same as the wrapped one within ``FOLD_FROM · π`` of the
  point. The divergence study chose it (docs/design.md §5, docs/results.md).
- ``"wrapped"``: ``|scale ⊙ wrap(z − z_j)|`` in the search, ``wrap(z − z_j)`` in the policy
  and the value model (issue 14: coiled bodies read as 2π errors under the raw metric).
- ``"raw"``: the paper's plain Euclidean ``|scale ⊙ (z − z_j)|`` on unwrapped angles (the
  behaviour of format-1 rhddp).
- ``scale (nz,)``, stored in the library: per-dimension weights of every metric.
- ``k > 1``: among the ``k`` nearest points by the metric, the one whose local value model
  predicts the highest value at ``z``.

Shapes: ``z: (P, nz)``, ``u: (P, m)``, ``K: (P, m, nz)``, ``V0: (P,)``, ``Vz: (P, nz)``,
``Vzz: (P, nz, nz)``, ``trajectory: (P,)`` int, ``scale, period: (nz,)``.

File format 2: one ``.npz`` archive (no pickles) with the arrays above (``scale`` and
``period`` included) and a JSON ``metadata`` entry: ``format_version``, ``coordinates``
("internal": the system's stored coordinates, the swimmer's internal ones), the system's
parameters (the swimmer's: :func:`rhddp.swimmer.system.swimmer_metadata`), the reward
weights, and anything the builder adds.
:meth:`TrajectoryLibrary.load` validates it. A library of another system than the swimmer
has no ``n_links``; its metadata gives ``period`` (a list of ``nz`` floats) and, for the rate
limit, ``rates`` (:data:`rhddp.system.Rates`). Format-1 files (no ``period``) still load; they
get the period derived from their ``n_links``, so they behave exactly as a format-2 library
built from the same points: wrapped (and folded) under the default metric, their old
behaviour under ``metric="raw"``. Saving writes format 2.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rhddp.settings import check_gain_cap

FORMAT_VERSION = 2
#: Older formats :meth:`TrajectoryLibrary.load` reads (module docstring).
READABLE_FORMATS = (1, 2)
_ARRAYS = ("z", "u", "K", "V0", "Vz", "Vzz", "trajectory", "scale", "period")
_ARRAYS_V1 = _ARRAYS[:-1]
#: ``method="auto"`` searches exhaustively up to this many points, with a KD-tree above: the
#: torch search, and the compiled one for wrapped metrics with ``k = 1`` up to
#: :data:`_COMPILED_BRUTE_MAX` (faster than the tree on closed-loop queries of the divergence
#: study's libraries up to 6,150 points, ``benchmarks/bench_study_eval.py``, and of the grown
#: 10-link libraries up to 96,150 points, ``benchmarks/bench_library_growth.py
#: --kdtree-sizes``; docs/performance.md).
_BRUTE_FORCE_MAX = 2_000
_COMPILED_BRUTE_MAX = 100_000
#: The metadata :meth:`TrajectoryLibrary.check_compatible` compares where both sides name
#: them: the swimmer's parameters, the control period, the reward weights, another system's
#: ``system`` name.
COMPATIBILITY_KEYS = ("n_links", "link_length", "link_mass", "kn", "kt", "dt", "substeps",
                      "cx", "cu", "system")

#: Metrics of :meth:`TrajectoryLibrary.nearest` (module docstring); the first is the default.
METRICS = ("folded", "wrapped", "raw")
#: The controller's metric unless told otherwise.
DEFAULT_METRIC = METRICS[0]
#: Where the ``"folded"`` metric's ``dz`` starts to fold back, as a share of a half period
#: (chosen by the divergence study, docs/results.md; :mod:`analysis.studies.divergence.fold_check`).
FOLD_FROM = 0.6
#: How the ``"folded"`` metric bends a periodic difference beyond ``fold_from`` of a half
#: period (:func:`folded_difference`): ``"fold"`` (the default: back linearly to 0 at a half
#: period, continuous) or ``"clip"`` (held at ``±fold_from`` of a half period: bounded, but
#: still jumping at a half period; the divergence study's alternative, docs/studies/divergence.md).
FOLDS = ("fold", "clip")


def check_metric(metric: str, k: int = 1) -> None:
    """Raise ValueError, naming the value, unless ``metric`` is one of :data:`METRICS` and
    ``k`` an int >= 1."""
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"k (candidates of the value-based choice) must be an int >= 1, "
                         f"got {k!r}")


def _swimmer_dim(n_links: int) -> int:
    """A ``d``-link swimmer's internal dimension ``2d + 3`` (docs/design.md §3): the stored
    layout of every library whose metadata gives ``n_links``."""
    return 2 * n_links + 3


def angle_period(n_links: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``(2d+3,)`` period of each of a ``d``-link swimmer's internal coordinates: 2π on the
    relative angles ``REL_ANG = 2 .. d``, 0 (none) elsewhere (docs/design.md §3; the layout
    of format-1 files, which store no period)."""
    period = torch.zeros(_swimmer_dim(n_links), dtype=dtype)
    period[2 : n_links + 1] = 2 * math.pi
    return period


def swimmer_rates(n_links: int) -> tuple[tuple[int, int], ...]:
    """The :data:`rhddp.system.Rates` of a ``d``-link swimmer's internal coordinates: joint
    ``j``'s relative angular velocity ``θ̇_{j+1} − θ̇_j`` (``ANGVEL = d+3 ..``)."""
    w = n_links + 3
    return tuple((w + j + 1, w + j) for j in range(n_links - 1))


def wrapped_difference(a: torch.Tensor, b: torch.Tensor, period: torch.Tensor | float):
    """``a − b`` with each periodic coordinate (``period > 0``) wrapped to
    ``(−period/2, period/2]``; ``period`` broadcasts against ``a − b`` (0: not periodic).

    The one implementation of "the wrapped difference ``z − z_j``": distances, the policy's
    ``dz`` and value predictions all call it (docs/design.md §5).
    """
    d = a - b
    period = torch.as_tensor(period, dtype=d.dtype, device=d.device)
    periodic = period > 0
    p = torch.where(periodic, period, torch.ones_like(period))
    half = p / 2
    # remainder lies in [0, p); rounding can return p itself, which the last line folds back
    w = half - torch.remainder(half - d, p)
    w = torch.where(w <= -half, w + p, w)
    return torch.where(periodic, w, d)


#: The library controller's default gain cap (docs/design.md §5, "Gain cap"): no point's gain
#: norm above ``GAIN_CAP`` times the library's median gain norm.
GAIN_CAP = 5.0


def check_fold(fold_from: float, fold: str) -> None:
    """Raise ValueError, naming the value, unless ``0 < fold_from < 1`` and ``fold`` is one of
    :data:`FOLDS` (:func:`folded_difference`'s parameters)."""
    if not 0.0 < float(fold_from) < 1.0:
        raise ValueError(f"fold_from must lie in (0, 1), got {fold_from!r}")
    if fold not in FOLDS:
        raise ValueError(f"fold must be one of {FOLDS}, got {fold!r}")


def folded_difference(a: torch.Tensor, b: torch.Tensor, period: torch.Tensor | float,
                      fold_from: float = FOLD_FROM, fold: str = FOLDS[0]):
    """:func:`wrapped_difference` with each periodic coordinate folded: ``w`` where
    ``|w| <= c``, else ``sign(w) · c · (h − |w|) / (h − c)``, with ``h`` half the period and
    ``c = fold_from · h`` (``0 < fold_from < 1``). Continuous and ``period``-periodic in
    ``a``, 0 at a half period, at most ``c`` in size; identical to the wrapped difference
    within ``c`` of ``b``. ``fold="clip"`` (:data:`FOLDS`): ``sign(w) · c`` beyond ``c``
    instead (bounded like the fold, but jumping by ``2c`` at a half period)."""
    check_fold(fold_from, fold)
    w = wrapped_difference(a, b, period)
    period = torch.as_tensor(period, dtype=w.dtype, device=w.device)
    h = period / 2
    c = fold_from * h
    beyond = (period > 0) & (w.abs() > c)
    if fold == "clip":
        return torch.where(beyond, torch.sign(w) * c, w)
    back = torch.sign(w) * c * (h - w.abs()) / torch.where(period > 0, h - c, torch.ones_like(h))
    return torch.where(beyond, back, w)


@dataclass
class TrajectoryLibrary:
    """Local linear controllers pooled from receding-horizon trajectories.

    Args:
        z: ``(P, nz)`` stored states.
        u: ``(P, m)`` stored controls.
        K: ``(P, m, nz)`` feedback gains.
        V0, Vz, Vzz: value model at each point (``(P,)``, ``(P, nz)``, ``(P, nz, nz)``);
            zeros if not given.
        trajectory: ``(P,)`` id of the trajectory each point came from.
        scale: ``(nz,)`` metric weights: distances are ``|scale ⊙ (z − z_j)|`` (wrapped or
            raw, module docstring); ones if not given.
        period: ``(nz,)`` period of each coordinate, 0 where it is not periodic; if not
            given, the metadata's ``period``, or :func:`angle_period` of ``n_links`` (2π on
            a swimmer's relative angles).
        metadata: :meth:`rhddp.system.StoredCoordinates.metadata` (the swimmer's:
            :func:`rhddp.swimmer.system.swimmer_metadata`); must contain ``n_links`` (a
            swimmer library) or ``period`` (module docstring).
    """

    z: torch.Tensor
    u: torch.Tensor
    K: torch.Tensor
    V0: torch.Tensor | None = None
    Vz: torch.Tensor | None = None
    Vzz: torch.Tensor | None = None
    trajectory: torch.Tensor | None = None
    scale: torch.Tensor | None = None
    period: torch.Tensor | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        z = self.z
        if z.ndim != 2:
            raise ValueError(f"z must have shape (P, nz), got {tuple(z.shape)}")
        P, nz = z.shape
        if "n_links" in self.metadata:  # a swimmer library (module docstring)
            d = int(self.metadata["n_links"])
            if nz != _swimmer_dim(d):
                raise ValueError(f"z has {nz} columns, but a {d}-link internal state has "
                                 f"{_swimmer_dim(d)}")
            m = d - 1
        elif "period" in self.metadata or self.period is not None:
            m = self.u.shape[-1] if self.u.ndim == 2 else -1
        else:
            raise ValueError("library metadata must contain 'n_links' (a swimmer library) or "
                             "'period' (another system's, rhddp.library)")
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
        if self.period is None:
            self.period = (torch.as_tensor(self.metadata["period"], dtype=z.dtype)
                           if "period" in self.metadata else
                           angle_period(int(self.metadata["n_links"]), z.dtype))
        expected = {
            "u": (P, m), "K": (P, m, nz), "V0": (P,), "Vz": (P, nz), "Vzz": (P, nz, nz),
            "trajectory": (P,), "scale": (nz,), "period": (nz,),
        }
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if got != shape:
                raise ValueError(f"library field {name} must have shape {shape}, got {got}")
        for name in ("z", "u", "K", "scale", "period"):
            if not bool(torch.isfinite(getattr(self, name)).all()):
                raise ValueError(f"library field {name} contains NaN or inf")
        if bool((self.scale <= 0).any()):
            raise ValueError(f"library scale must be positive, got {self.scale.tolist()}")
        if bool((self.period < 0).any()):
            raise ValueError(f"library period must be >= 0 (0: not periodic), got "
                             f"{self.period.tolist()}")
        self.period = self.period.to(z.dtype)
        self.trajectory = self.trajectory.long()
        self._trees: dict[str, Any] = {}

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return self.z.shape[0]

    @property
    def n_links(self) -> int:
        """A swimmer library's number of links (KeyError for another system's)."""
        return int(self.metadata["n_links"])

    @property
    def rates(self) -> tuple[tuple[int, int], ...] | None:
        """The :data:`rhddp.system.Rates` of the rate limit: the metadata's ``rates``, a
        swimmer's joint rates (:func:`swimmer_rates`), or None."""
        if "rates" in self.metadata:
            return tuple((int(a), int(b)) for a, b in self.metadata["rates"])
        if "n_links" in self.metadata:
            return swimmer_rates(self.n_links)
        return None

    @property
    def n_trajectories(self) -> int:
        return int(torch.unique(self.trajectory).numel()) if len(self) else 0

    def merge(self, other: TrajectoryLibrary) -> TrajectoryLibrary:
        """A new library with the points of both; ``other``'s trajectory ids are shifted."""
        self.check_compatible(other.metadata)
        if not torch.equal(self.scale, other.scale.to(self.scale.dtype)):
            raise ValueError("cannot merge libraries with different metric scales")
        if not torch.equal(self.period, other.period.to(self.period.dtype)):
            raise ValueError(f"cannot merge libraries with different periods "
                             f"({self.period.tolist()} and {other.period.tolist()})")
        shift = int(self.trajectory.max()) + 1 if len(self) else 0
        cat = lambda a, b: torch.cat((a, b.to(a.dtype)))  # noqa: E731
        return TrajectoryLibrary(
            z=cat(self.z, other.z), u=cat(self.u, other.u), K=cat(self.K, other.K),
            V0=cat(self.V0, other.V0), Vz=cat(self.Vz, other.Vz), Vzz=cat(self.Vzz, other.Vzz),
            trajectory=torch.cat((self.trajectory, other.trajectory + shift)),
            scale=self.scale.clone(), period=self.period.clone(), metadata=dict(self.metadata),
        )

    def subset(self, trajectories) -> TrajectoryLibrary:
        """The library restricted to the given trajectory ids."""
        keep = torch.isin(self.trajectory, torch.as_tensor(list(trajectories), dtype=torch.long))
        return TrajectoryLibrary(
            z=self.z[keep], u=self.u[keep], K=self.K[keep], V0=self.V0[keep], Vz=self.Vz[keep],
            Vzz=self.Vzz[keep], trajectory=self.trajectory[keep], scale=self.scale.clone(),
            period=self.period.clone(), metadata=dict(self.metadata),
        )

    def check_compatible(self, metadata: dict[str, Any]) -> None:
        """Raise ValueError if ``metadata`` describes a different system or reward (the
        parameters both name, of :data:`COMPATIBILITY_KEYS`)."""
        for key in COMPATIBILITY_KEYS:
            if key in metadata and key in self.metadata:
                a, b = metadata[key], self.metadata[key]
                if isinstance(a, str) or isinstance(b, str):
                    same = a == b
                else:
                    same = np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
                if not same:
                    raise ValueError(
                        f"library was built for {key}={b!r}, but {key}={a!r} was requested"
                    )

    def gain_factors(self, cap: float | None = None) -> torch.Tensor:
        """Per-point factors ``(P,)`` in ``(0, 1]`` that bring every gain's spectral norm
        ``|K_j|₂`` down to at most ``cap`` times the library's median ``|K_j|₂`` (for an even
        count the lower of the two middle norms, :func:`torch.median`'s; docs/design.md §5,
        "Gain cap"): ``min(1, cap · median / |K_j|₂)``. Ones when ``cap``
        is None or the median gain is 0 (a library of open-loop points). The norms are
        computed once per library."""
        if cap is None:
            return self.z.new_ones(self.z.shape[0])
        check_gain_cap(cap)
        norms = self._trees.get("gain_norms")
        if norms is None:
            norms = (torch.linalg.matrix_norm(self.K, ord=2) if self.K.numel() else
                     self.K.new_zeros(self.K.shape[0]))
            self._trees["gain_norms"] = norms
        if not norms.numel():
            return norms.new_ones(0)
        bound = float(cap) * float(norms.median())
        if bound <= 0.0:
            return torch.ones_like(norms)
        return (bound / norms.clamp(min=torch.finfo(norms.dtype).tiny)).clamp(max=1.0)

    # ------------------------------------------------------------------ queries
    def difference(self, z: torch.Tensor, j: torch.Tensor, metric: str = DEFAULT_METRIC, *,
                   fold_from: float = FOLD_FROM, fold: str = FOLDS[0]):
        """``z − z_j`` as the policy and the value model see it: ``z (..., nz)`` and
        indices ``j (...)`` -> ``(..., nz)``: wrapped (:func:`wrapped_difference`), plain
        under ``metric="raw"``, folded (:func:`folded_difference` with ``fold_from`` and
        ``fold``) under ``"folded"``."""
        check_metric(metric)
        zj = self.z[j]
        if metric == "raw":
            return z - zj
        if metric == "folded":
            return folded_difference(z, zj, self.period, fold_from, fold)
        return wrapped_difference(z, zj, self.period)

    def predict_value(self, z: torch.Tensor, j: torch.Tensor,
                      metric: str = DEFAULT_METRIC, *, fold_from: float = FOLD_FROM,
                      fold: str = FOLDS[0]):
        """``V0_j + V_z,j·dz + ½ dzᵀ V_zz,j dz`` with ``dz`` = :meth:`difference`:
        ``z (..., nz)``, ``j (...)`` -> ``(...,)``."""
        dz = self.difference(z, j, metric, fold_from=fold_from, fold=fold)
        quad = (dz[..., None, :] @ self.Vzz[j] @ dz[..., :, None])[..., 0, 0]
        return self.V0[j] + (self.Vz[j] * dz).sum(-1) + 0.5 * quad

    def nearest(self, zq: torch.Tensor, method: str = "auto", *, metric: str = DEFAULT_METRIC,
                k: int = 1, fold_from: float = FOLD_FROM, fold: str = FOLDS[0]
                ) -> torch.Tensor:
        """Indices of the nearest stored points: ``zq (..., nz)`` -> ``(...,)`` long.

        method: ``"brute"`` (batched distances), ``"kdtree"`` (scipy's cKDTree with
        sliding-midpoint splits, built once per library and metric; periodic coordinates
        through its ``boxsize``), or ``"auto"`` (brute for small libraries).
        metric: ``"wrapped"``, ``"raw"`` or ``"folded"`` (module docstring; ``"folded"``
            searches as ``"wrapped"`` does), weighted by ``scale``.
        k: 1, the nearest point; ``k > 1``: among the ``k`` nearest (fewer if the library
        is smaller), the point whose value model (:meth:`predict_value`, ``fold_from`` and
        ``fold`` its ``"folded"`` metric's) is highest at ``zq``.
        Both methods are exact; ties resolve to the lower index in ``brute``.
        """
        check_metric(metric, k)
        if zq.shape[-1] != self.z.shape[1]:
            raise ValueError(
                f"query must have shape (..., {self.z.shape[1]}), got {tuple(zq.shape)}"
            )
        if len(self) == 0:
            raise ValueError("the library is empty")
        batch = zq.shape[:-1]
        q = zq.reshape(-1, zq.shape[-1]).to(self.z.dtype)
        k = min(int(k), len(self))
        if method == "auto":
            compiled = k == 1 and bool(self._periodic_columns(metric))
            limit = _COMPILED_BRUTE_MAX if compiled else _BRUTE_FORCE_MAX
            method = "brute" if len(self) <= limit else "kdtree"
        search = "wrapped" if metric == "folded" else metric  # the same distances
        if method == "brute":
            idx = self._nearest_brute(q, search, k)
        elif method == "kdtree":
            idx = self._nearest_kdtree(q, search, k)
        else:
            raise ValueError(f"method must be 'auto', 'brute' or 'kdtree', got {method!r}")
        if k > 1:  # (Q, k) candidates, nearest first: keep the highest predicted value
            best = self.predict_value(q[:, None, :], idx, metric, fold_from=fold_from,
                                      fold=fold).argmax(-1)
            idx = idx.gather(1, best[:, None])[:, 0]
        return idx.reshape(batch)

    def _periodic_columns(self, metric: str) -> list[int]:
        return [] if metric == "raw" else torch.nonzero(self.period > 0).flatten().tolist()

    def _nearest_brute(self, q: torch.Tensor, metric: str, k: int) -> torch.Tensor:
        s = self.scale
        cols = self._periodic_columns(metric)
        if k == 1 and cols and q.device.type == "cpu" and not q.requires_grad:
            # the compiled loop (rhddp._nearest): the same distances, without the (Q, P)
            # wrapped difference of every periodic column, pruned by the bounds it kept from
            # the last call (a closed loop's queries move a little per step)
            return torch.from_numpy(self._tracked()(q.detach().numpy(),
                                                    torch.get_num_threads()))
        if not cols:
            dist = torch.cdist(q * s, self.z * s)
        else:
            # the plain part in one cdist, then each periodic column as a (Q, P) wrapped
            # difference: memory stays that of the distance matrix
            flat = torch.ones_like(s)
            flat[cols] = 0.0
            dist = torch.cdist(q * (s * flat), self.z * (s * flat)).square()
            for c in cols:
                w = wrapped_difference(q[:, c, None], self.z[None, :, c], self.period[c])
                dist += (s[c] * w).square()
        if k == 1:
            return dist.argmin(-1)
        return torch.topk(dist, k, dim=-1, largest=False, sorted=True).indices

    def _columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The points by column ``(nz, P)``, the scale and the period as numpy arrays of the
        points' type, for :func:`rhddp._nearest.nearest_wrapped` (made once per library)."""
        if "columns" not in self._trees:
            z = self.z.detach().numpy()
            self._trees["columns"] = (np.ascontiguousarray(z.T),
                                      self.scale.detach().numpy().astype(z.dtype),
                                      self.period.detach().numpy().astype(z.dtype))
        return self._trees["columns"]

    def _tracked(self):
        """The compiled search that keeps bounds between calls
        (:class:`rhddp._nearest.TrackedNearest`), made once per library."""
        if "tracked" not in self._trees:
            from rhddp._nearest import TrackedNearest

            self._trees["tracked"] = TrackedNearest(*self._columns())
        return self._trees["tracked"]

    def _nearest_kdtree(self, q: torch.Tensor, metric: str, k: int) -> torch.Tensor:
        tree = self._kdtree(metric)
        qs = self._tree_points(q, metric)
        # a second worker thread costs more than it saves below a few thousand queries
        workers = torch.get_num_threads() if len(qs) >= 4096 else 1
        _, idx = tree.query(qs, k=k, workers=workers)
        return torch.from_numpy(np.asarray(idx, dtype=np.int64))

    def _box(self, metric: str) -> np.ndarray | None:
        """cKDTree's ``boxsize``: the scaled period of each periodic column, 0 elsewhere
        (``None``: no periodic column)."""
        if not self._periodic_columns(metric):
            return None
        return (self.scale * self.period).detach().cpu().numpy()

    def _tree_points(self, z: torch.Tensor, metric: str) -> np.ndarray:
        """Scaled points, periodic columns moved into ``[0, boxsize)`` as cKDTree requires."""
        pts = (z * self.scale).detach().cpu().numpy()
        box = self._box(metric)
        if box is not None:
            cols = box > 0
            wrapped = np.mod(pts[:, cols], box[cols])
            # np.mod of a tiny negative number can round to the box size itself
            pts[:, cols] = np.where(wrapped >= box[cols], 0.0, wrapped)
        return pts

    def _kdtree(self, metric: str = "raw"):
        if metric not in self._trees:
            from scipy.spatial import cKDTree

            # sliding-midpoint splits (balanced_tree=False): trajectory points are clustered
            # along curves, where median splits make poorer cells (faster queries on
            # trajectory-like libraries: docs/performance.md, benchmarks/bench_components.py);
            # the search stays exact (a tie between equidistant points may resolve to another index)
            self._trees[metric] = cKDTree(self._tree_points(self.z, metric),
                                          balanced_tree=False, boxsize=self._box(metric))
        return self._trees[metric]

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
        """Read and validate a library file (format 2, or format 1 with the period derived
        from its ``n_links``: module docstring).

        Args:
            expect: metadata the caller needs (e.g.
                :func:`rhddp.swimmer.system.swimmer_metadata` of the swimmer it will
                control); a mismatch is a ValueError naming the field.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no library file at {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                if "metadata" not in data.files:
                    raise ValueError(f"library file {path} lacks ['metadata']")
                meta = json.loads(str(data["metadata"]))
                arrays = {k: data[k] for k in _ARRAYS if k in data.files}
        except (zipfile.BadZipFile, EOFError, OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"library file {path} is corrupt or truncated: {exc}") from exc
        except ValueError as exc:
            if "lacks" in str(exc):
                raise
            raise ValueError(f"library file {path} is corrupt or truncated: {exc}") from exc
        version = meta.get("format_version")
        if version not in READABLE_FORMATS:
            raise ValueError(
                f"library file {path} has format_version {version!r}; this rhddp reads "
                f"{', '.join(map(str, READABLE_FORMATS))}"
            )
        names = _ARRAYS_V1 if version == 1 else _ARRAYS
        missing = [k for k in names if k not in arrays]
        if missing:
            raise ValueError(f"library file {path} lacks {missing}")
        # a format-1 file has no period: the constructor derives it from n_links
        arrays = {k: arrays[k] for k in names}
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
