"""`marl-robobo reproduce` on a tiny budget, and the notebooks executed on its results."""

from pathlib import Path

import nbformat
import pandas as pd
import pytest
from click.testing import CliRunner
from nbclient import NotebookClient

from marl_robobo.cli import main
from marl_robobo.experiments.reproduce import PROTOCOLS

ARGS = ["--seeds", "2", "--epochs", "2", "--steps", "30", "--episodes", "1", "--workers", "2"]
NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    result = CliRunner().invoke(main, ["reproduce", "--out", str(out), *ARGS])
    assert result.exit_code == 0, result.output
    return out


def test_every_figure_is_written(results):
    figures = sorted((results / "figures").glob("*.png"))
    names = {p.stem for p in figures}
    for stem in ("fig2a", "fig2b", "fig2c", "fig3a", "fig3b", "fig3c", "fig3d", "fig3e", "fig3f"):
        assert stem in names
    for stem in ("fig1a", "fig1b", "fig1c", "fig1d", "fig1e"):
        assert f"{stem}_obstacle_avoidance" in names
    for protocols in PROTOCOLS.values():
        assert all(f"distribution_{p}" in names for p in protocols)  # per-episode spreads
    assert {"refinement_obstacle_avoidance_refined", "refinement_foraging_refined"} <= names
    assert all(p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG" for p in figures)
    assert any(n.startswith("baselines_") for n in names)


def test_metric_tables_are_tidy(results):
    for task, protocols in PROTOCOLS.items():
        table = pd.read_csv(results / f"metrics_{task}.csv")
        keys = ["protocol", "seed", "epoch"] + (["agent"] if task == "predator_prey" else [])
        keys += ["restart"] if "restart" in table else []  # a refined run's Q-learning restarts
        assert not table.duplicated(keys).any()
        assert set(table.protocol) == set(protocols) and set(table.seed) == {0, 1}
        assert (results / f"evaluation_{task}.csv").stat().st_size > 0
        assert (results / f"agent_{task}.gif").stat().st_size > 1000


def test_transfer_sets_nominal_beside_randomized_tables(results):
    table = pd.read_csv(results / "transfer.csv")
    assert set(table.profile) == {"robobo_hardware", "stress"}
    assert set(table.protocol) == {"obstacle_avoidance_refined", "obstacle_avoidance_dr", "foraging_refined", "foraging_dr",
                                   "predator_prey_capture", "predator_prey_dr"}  # fmt: skip
    assert table.groupby("protocol").seed.nunique().eq(2).all()
    report = (results / "report.md").read_text()
    assert "## Sim-to-real transfer" in report
    hardware = table[(table.protocol == "obstacle_avoidance_dr") & (table.profile == "robobo_hardware") & (table.measure == "crashes_per_1000_steps")]
    safe = int((hardware.groupby("run").perturbed.max() <= 2).sum())
    assert f"Under robobo_hardware, {safe} of 2 randomized tables crash at most 2 times per 1000 steps on every map." in report
    for task in ("obstacle_avoidance", "foraging", "predator_prey"):
        assert (results / "figures" / f"transfer_{task}.png").stat().st_size > 10_000


def test_run_again_into_its_folder_it_takes_the_finished_work_from_there(results, tmp_path):
    """Runs resume, and evaluations and transfer scores are kept in OUT/kept/: a rerun (after an
    interruption, say) writes the same report from what is there."""
    import shutil

    again = tmp_path / "results"
    shutil.copytree(results, again)
    (kept,) = (again / "kept").glob("evaluation-predator_prey_capture-*.csv")
    pd.read_csv(kept).assign(marker=7).to_csv(kept, index=False)  # a kept evaluation is read, not run again
    result = CliRunner().invoke(main, ["reproduce", "--out", str(again), *ARGS])
    assert result.exit_code == 0, result.output
    for name in ("report.md", "evaluation_obstacle_avoidance.csv", "evaluation_foraging.csv", *(f"metrics_{t}.csv" for t in PROTOCOLS)):
        assert (again / name).read_bytes() == (results / name).read_bytes(), name
    chase = pd.read_csv(again / "evaluation_predator_prey.csv")
    assert (chase.marker == 7).eq(chase.protocol == "predator_prey_capture").all()
    pd.testing.assert_frame_equal(chase.drop(columns="marker"), pd.read_csv(results / "evaluation_predator_prey.csv"))
    assert len(list((again / "kept" / "transfer").glob("*.csv"))) == 2 * len(list((results / "kept" / "transfer").glob("*.csv")))
    # (the copy's run folders are other paths, so their transfer rows, which name them, are scored again)


def test_report_opens_with_the_verdicts(results):
    report = (results / "report.md").read_text()
    headings = [line for line in report.splitlines() if line.startswith("## ")]
    assert headings[0] == "## Summary: the paper's claims"
    summary = report.split("## Summary: the paper's claims", 1)[1].split("\n## ", 1)[0]
    assert "| task " in summary and "| verdict " in summary
    rows = [line for line in summary.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) >= 15 and all(any(v in row for v in ("holds", "does not hold", "not comparable")) for row in rows)
    assert "(1 seeds)" not in report and "2 seeds per protocol" in report
    assert "the greedy table of `obstacle_avoidance_refined`, seed 0, on `oa_maze`" in report


def test_report_names_every_task_with_its_claims_and_tables(results):
    report = (results / "report.md").read_text()
    for heading in ("Obstacle avoidance", "Foraging", "Predator prey"):
        assert f"## {heading}" in report
    assert report.count("**The paper:**") == 3 and "| state |" in report
    assert "object_front" in report and "target_close_centre" in report and "prey_close_centre" in report


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebooks_execute(results, notebook, monkeypatch):
    monkeypatch.setenv("MARL_ROBOBO_RESULTS", str(results))
    nb = nbformat.read(notebook, as_version=4)
    assert all(not cell.get("outputs") for cell in nb.cells if cell.cell_type == "code"), "stored with outputs"
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(results)}}).execute()
    assert any(o.get("output_type") == "display_data" for c in nb.cells for o in c.get("outputs", []))


def test_a_notebook_run_from_its_folder_finds_the_results(results, tmp_path, monkeypatch):
    """As a user starts Jupyter in notebooks/ after `marl-robobo reproduce --out results`."""
    import shutil

    monkeypatch.delenv("MARL_ROBOBO_RESULTS", raising=False)
    shutil.copytree(results, tmp_path / "results")
    (tmp_path / "notebooks").mkdir()
    nb = nbformat.read(NOTEBOOKS[0], as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path / "notebooks")}}).execute()
    assert any(o.get("output_type") == "display_data" for c in nb.cells for o in c.get("outputs", []))


def test_six_notebooks_ship():
    assert {p.stem for p in NOTEBOOKS} == {"obstacle_avoidance", "foraging", "predator_prey", "cotraining", "crossplay", "sim_to_real"}
