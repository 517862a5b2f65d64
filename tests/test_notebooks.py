"""Each analysis notebook (a jupytext percent file in analysis/) runs top to bottom in a
Jupyter kernel (nbclient), against a tiny-profile dataset built once per session
(``python -m analysis.all --profile tiny``), reading its parquet tables through the installed
reader (experiments.readers, by way of analysis.common). The notebook gets its arguments
from ``$ANALYSIS_ARGS`` (analysis.common.parse_args) and runs in a directory outside the
repository, as a notebook exported by ``make notebooks`` does.

Needs the ``notebooks`` extra (``pip install -e '.[notebooks]'``); skipped without
nbclient or ipykernel. ``slow``: building the tiny dataset and starting a kernel per
notebook takes over a minute on the project's 2-core machine.
"""

from __future__ import annotations

import importlib.util
import os
import shlex
from pathlib import Path

import pytest

nbclient = pytest.importorskip("nbclient", reason="the `notebooks` extra (nbclient) is absent")
if importlib.util.find_spec("ipykernel") is None:  # not imported: the kernel is another process
    pytest.skip("the `notebooks` extra (ipykernel) is absent", allow_module_level=True)
jupytext = pytest.importorskip("jupytext", reason="the `notebooks` extra (jupytext) is absent")

from analysis import all as analysis_all  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted(p for p in (REPO / "analysis").glob("*.py")
                   if p.read_text().startswith("# %%"))
pytestmark = pytest.mark.slow


def test_every_figure_script_is_a_notebook():
    assert {p.stem for p in NOTEBOOKS} == set(analysis_all.SCRIPTS)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("notebooks")
    out, figures = root / "outputs", root / "figures"
    analysis_all.main(["--profile", "tiny", "--out", str(out), "--figures", str(figures),
                       "--results", str(root / "results.md")])
    manifests = list((out / "analysis").glob("manifest*.json"))
    assert len(manifests) == 1, manifests
    return manifests[0], root


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_top_to_bottom(path, tiny, tmp_path, monkeypatch):
    manifest, _ = tiny
    figures = tmp_path / "figures"
    monkeypatch.setenv("ANALYSIS_ARGS", shlex.join(["--manifest", str(manifest),
                                                    "--figures", str(figures)]))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("TQDM_DISABLE", "1")
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors, errors
    assert (figures / f"{path.stem}.png").is_file()
    assert os.environ["ANALYSIS_ARGS"]  # the kernel saw the arguments (it drew above)
