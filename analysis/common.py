"""What every analysis script shares: its arguments, reading the pipeline's tables, saving
figures (PNG and PDF, matplotlib Agg) and recording the numbers behind them.

A script reads only the parquet tables of finished runs (``<run_dir>/tables/*.parquet``, the
schema of :mod:`experiments.sinks.parquet_sink`) and, for the geometry of a drawing, the run's
resolved ``config.yaml``. Which runs: ``--data`` (run directories, or sweep directories whose
finished runs are all read); without it, the run directories that ``python -m analysis.all``
last used for that script in the default profile (``outputs/analysis/manifest.json``; other
profiles: ``manifest-<profile>.json``, pass ``--manifest``), so that a script, or the notebook
jupytext opens from it, can be re-run on its own. A notebook has no command line: it takes
its arguments from ``$ANALYSIS_ARGS`` (e.g. ``--manifest outputs/analysis/manifest-quick.json``).
Tables are read through the installed reader :mod:`experiments.readers`.

Numbers go into ``<figures>/numbers.json``, one section per script, which
:mod:`analysis.results` quotes in ``docs/results.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from experiments.readers import finished_runs, read_runs  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
FIGURES = REPO / "docs" / "figures"
OUTPUTS = REPO / "outputs"
MANIFEST = OUTPUTS / "analysis" / "manifest.json"
NUMBERS = "numbers.json"
DONE = "done.json"  # the pipeline's completion marker (experiments.rundir.DONE)
NOTEBOOK_ARGS = "ANALYSIS_ARGS"  # a notebook's command-line arguments


# ---------------------------------------------------------------------- arguments
def parse_args(key: str, description: str, argv: list[str] | None = None, *,
               needs_data: bool = True) -> argparse.Namespace:
    """``--data``, ``--figures``, ``--manifest`` of script ``key``; defaults in a notebook.

    ``data`` comes back as a list of run directories (finished runs only); a script with
    ``needs_data=False`` reads none and accepts the options only for uniformity.
    """
    p = argparse.ArgumentParser(prog=f"python -m analysis.{key}", description=description)
    p.add_argument("--data", nargs="+", type=Path, default=None,
                   help="run or sweep directories (default: the manifest's entry)")
    p.add_argument("--figures", type=Path, default=FIGURES, help="where figures go")
    p.add_argument("--manifest", type=Path, default=MANIFEST,
                   help="run directories per script, written by analysis.all")
    if argv is None:
        # a notebook has no command line: its arguments come from $ANALYSIS_ARGS, e.g.
        # "--manifest outputs/analysis/manifest-quick.json" (README, "Notebooks")
        argv = shlex.split(os.environ.get(NOTEBOOK_ARGS, "")) if _in_notebook() \
            else sys.argv[1:]
    args = p.parse_args(argv)
    if not needs_data:
        args.data = []
    elif args.data is None:
        args.data = manifest_entry(args.manifest, key)
    args.data = run_dirs(args.data)
    args.figures.mkdir(parents=True, exist_ok=True)
    return args


def _in_notebook() -> bool:
    """Running in a Jupyter kernel (not merely with ipykernel imported, as in a test)."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    return type(shell).__name__ == "ZMQInteractiveShell"


def manifest_entry(path: Path, key: str) -> list[Path]:
    if not Path(path).is_file():
        raise SystemExit(f"no --data given and no manifest at {path}: run `python -m "
                         "analysis.all` first, or pass --data <run or sweep directories>")
    entry = json.loads(Path(path).read_text()).get(key)
    if entry is None:
        raise SystemExit(f"the manifest {path} has no entry for {key!r}")
    return [Path(p) for p in entry]


def run_dirs(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Finished run directories: each path itself if it is one, else its finished subdirs
    (the installed reader, :func:`experiments.readers.finished_runs`)."""
    return finished_runs(paths)


# ---------------------------------------------------------------------- reading
def read(dirs: Iterable[Path], table: str, columns: list[str] | None = None) -> pd.DataFrame:
    """Table ``table`` of the given runs, concatenated (runs without it are skipped);
    ``columns``: only these (the ``steps`` tables are large). The installed reader,
    :func:`experiments.readers.read_runs`, so a notebook opened anywhere reads the same."""
    return read_runs(dirs, table, columns)


def stack(series: pd.Series) -> np.ndarray:
    """A list column as a 2-D array ``(rows, k)``."""
    return np.stack(series.to_numpy()) if len(series) else np.zeros((0, 0))


def run_config(run_dir: Path) -> dict[str, Any]:
    """The run's resolved ``config.yaml`` as a dict (empty if absent)."""
    from omegaconf import OmegaConf

    f = Path(run_dir) / "config.yaml"
    return OmegaConf.to_container(OmegaConf.load(f)) if f.is_file() else {}


def swimmer_for(run_dir: Path, n_links: int):
    """The run's swimmer (link lengths and masses from its config), for its geometry."""
    from experiments.config import SwimmerConfig, from_mapping, make_swimmer

    sw = run_config(run_dir).get("swimmer", {})
    return make_swimmer(from_mapping(SwimmerConfig, {**sw, "n_links": n_links}))


# ---------------------------------------------------------------------- writing
def save(fig, figures: Path, name: str) -> list[Path]:
    """``<figures>/<name>.png`` and ``.pdf``; closes the figure."""
    paths = [Path(figures) / f"{name}.png", Path(figures) / f"{name}.pdf"]
    fig.savefig(paths[0], dpi=130, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight", metadata={"CreationDate": None})
    plt.close(fig)
    return paths


def clean(value: Any) -> Any:
    """JSON-safe numbers: numpy scalars and arrays to Python, NaN/inf to None, keys to str."""
    if isinstance(value, Mapping):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [clean(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def update_numbers(figures: Path, key: str, data: Mapping[str, Any]) -> Path:
    """Set section ``key`` of ``<figures>/numbers.json`` (atomic rewrite of the file)."""
    path = Path(figures) / NUMBERS
    numbers = json.loads(path.read_text()) if path.is_file() else {}
    numbers[key] = clean(data)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(numbers, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def no_data(figures: Path, name: str, message: str) -> list[Path]:
    """A placeholder figure saying why there is nothing to draw."""
    fig, ax = plt.subplots(figsize=(6, 2))
    ax.text(0.5, 0.5, message, ha="center", va="center", wrap=True)
    ax.set_axis_off()
    return save(fig, figures, name)


def fmt(x: float | None, spec: str = ".2f", none: str = "n/a") -> str:
    return none if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def pct(x: float | None) -> str:
    """A fraction as a percentage with one decimal (``n/a`` for none)."""
    return fmt(None if x is None else 100 * x, ".1f")


def band(ax, g, x, style: dict, label: str, ls: str = "-") -> None:
    """Fractions ``g.fraction`` at ``x`` with their 95 % CP interval (``g.cp_lo``,
    ``g.cp_hi``) as error bars (the divergence figures)."""
    import numpy as np

    yerr = np.stack([g.fraction - g.cp_lo, g.cp_hi - g.fraction])
    ax.errorbar(x, g.fraction, yerr=yerr, capsize=3, ls=ls, lw=1, ms=5, label=label, **style)
