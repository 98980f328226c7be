"""Execute every notebook in ``notebooks/`` top to bottom on a fresh kernel.

The notebooks assert their key numbers in their cells (the lesson's RMSE and estimates, the
Lyapunov identities, skew symmetry, identifiability ranks, the payload comparison), so a
regression in the toolkit fails here. Each notebook runs with ``notebooks/`` as the working
directory, a 300 s timeout per cell, and fails on the first cell error. New notebooks are picked
up automatically. Marked ``slow`` (about a minute or two in all): ``-m "not slow"`` skips them.

The kernel is ipykernel running *this* interpreter (a kernel spec written to a temporary
``JUPYTER_PATH`` entry), so the notebooks see the same installed ``adaptrack`` as the tests, whatever
``python3`` kernel the machine has registered. Needs ``nbclient``, ``nbformat`` and ``ipykernel``
(the ``test`` extra).
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 300  # seconds, per cell
KERNEL_NAME = "adaptrack-notebook-tests"


@pytest.fixture(scope="module")
def kernel_name(tmp_path_factory):
    """A kernel spec for this interpreter, visible through ``JUPYTER_PATH`` for this module."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (adaptrack notebook tests)",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    previous = os.environ.get("JUPYTER_PATH")
    os.environ["JUPYTER_PATH"] = os.pathsep.join([str(root), *([previous] if previous else [])])
    yield KERNEL_NAME
    if previous is None:
        os.environ.pop("JUPYTER_PATH", None)
    else:
        os.environ["JUPYTER_PATH"] = previous


def test_notebooks_found():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOKS_DIR}"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path: Path, kernel_name: str):
    notebook = nbformat.read(path, as_version=4)
    with_outputs = [i for i, c in enumerate(notebook.cells) if c.cell_type == "code" and c.get("outputs")]
    assert not with_outputs, f"{path.name}: store notebooks without outputs (cells {with_outputs})"
    client = nbclient.NotebookClient(
        notebook,
        timeout=CELL_TIMEOUT,
        kernel_name=kernel_name,
        resources={"metadata": {"path": str(NOTEBOOKS_DIR)}},  # the kernel's working directory
        allow_errors=False,
    )
    started = time.perf_counter()
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        message = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))  # drop the traceback's colour codes
        pytest.fail(f"{path.name}: a cell failed\n{message}", pytrace=False)
    print(f"{path.name}: executed in {time.perf_counter() - started:.1f} s")
