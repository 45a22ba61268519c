"""Every notebook in notebooks/ runs top to bottom in its short mode (HEXO_NOTEBOOK_SHORT=1) without a cell
error, and its executed outputs hold every figure it is meant to show (inline PNGs: a library that forced a
non-interactive backend, or a plot that silently draws nothing, fails here) and the live Meshcat viewer it
starts. The notebooks read ../shared/ (HEXO_SHARED points them at it)."""

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
EXPECTED_FIGURES = {
    "01_emg_to_knee_torque_uci.ipynb": 5,  # raw EMG, envelopes, activations, forces, τ_EMG vs τ_ID
    "02_emg_driven_knee_study.ipynb": 4,  # the seed's Figs. 3-6
    "03_balance_recovery.ipynb": 2,  # Fig. 1 C-D COM/COP, UKF COM estimate
    "04_walking.ipynb": 3,  # gait cycle (angles, moments, GRF, residuals), pelvis residuals over the trial,
    # sit-to-stand (knee and hip moments, chair and floor forces, COM and COP)
}
LIVE_MESHCAT = {"02_emg_driven_knee_study.ipynb", "03_balance_recovery.ipynb", "04_walking.ipynb"}


def test_there_are_notebooks():
    assert NOTEBOOKS
    assert {p.name for p in NOTEBOOKS} == set(EXPECTED_FIGURES), "a notebook added or removed: list its figures"


def test_the_library_forces_no_matplotlib_backend():
    """The backend is the caller's (inline in a notebook, Agg in CI scripts): no module may pick one."""
    forcing = [str(p.relative_to(REPO)) for p in (REPO / "hexo_drake").rglob("*.py")
               if re.search(r"^\s*(matplotlib|mpl)\.use\(|^\s*plt\.switch_backend\(", p.read_text(), re.M)]
    assert not forcing


def images(notebook) -> int:
    return sum("image/png" in output.get("data", {}) for cell in notebook.cells if cell.cell_type == "code"
               for output in cell.get("outputs", []))


def text(notebook) -> str:
    return "\n".join(output.get("text", "") + str(output.get("data", {}).get("text/plain", ""))
                     for cell in notebook.cells if cell.cell_type == "code" for output in cell.get("outputs", []))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_in_short_mode_and_shows_its_figures(path, shared_dir, monkeypatch):
    monkeypatch.setenv("HEXO_NOTEBOOK_SHORT", "1")
    monkeypatch.setenv("HEXO_SHARED", str(shared_dir))
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's own (inline) backend, as a user has it
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(notebook, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()  # raises CellExecutionError, naming the cell, on any error
    errors = [output for cell in notebook.cells if cell.cell_type == "code"
              for output in cell.get("outputs", []) if output.get("output_type") == "error"]
    assert not errors
    assert images(notebook) == EXPECTED_FIGURES[path.name]
    if path.name in LIVE_MESHCAT:
        assert "StartMeshcat()" in "\n".join(c.source for c in notebook.cells if c.cell_type == "code")
        assert re.search(r"http://localhost:\d+", text(notebook)), "the live viewer's URL is not shown"
