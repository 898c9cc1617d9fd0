"""marl-robobo transfer, run for real on tiny runs: the tidy table, its retained shares, the
rank correlations, the figure, and where each profile lies against the training ranges."""

import math

import pandas as pd
import pytest
from click.testing import CliRunner

from marl_robobo.cli import main
from marl_robobo.experiments.transfer import retained


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    runner = CliRunner()
    for protocol in ("obstacle_avoidance", "obstacle_avoidance_dr"):
        args = ["train", protocol, "--seeds", "3", "--epochs", "1", "--steps", "30", "--out", str(out), "--no-evaluate"]
        result = runner.invoke(main, args)
        assert result.exit_code == 0, result.output
    return out


def test_transfer_writes_the_table_the_correlations_and_the_figure(tiny_runs, tmp_path):
    runs = sorted(str(p) for p in tiny_runs.iterdir() if p.is_dir())
    out = tmp_path / "transfer"
    result = CliRunner().invoke(main, ["transfer", *runs, "--profile", "robobo_hardware", "--profile", "stress",
                                       "--episodes", "2", "--steps", "60", "--workers", "2", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out / "transfer.csv")
    assert set(table.profile) == {"robobo_hardware", "stress"}
    assert set(table.measure) == {"crashes_per_1000_steps", "coverage"}
    assert len(table) == 6 * 2 * 4 * 2  # runs x profiles x maps x measures
    coverage = table[table.measure == "coverage"]
    assert (coverage.retained.round(9) == (coverage.perturbed / coverage.nominal).round(9)).all()
    # A nominal-trained run saw no randomization; the DR runs saw ranges whose centre neither profile sits at.
    assert set(table.position) == {"outside"}
    correlations = pd.read_csv(out / "transfer_correlation.csv")
    assert set(correlations.runs) == {6} and correlations.spearman.between(-1, 1).any()
    assert (out / "transfer.png").stat().st_size > 10_000


def test_transfer_names_a_bad_profile_and_a_folder_that_is_no_run(tiny_runs, tmp_path):
    run = str(next(p for p in tiny_runs.iterdir() if p.is_dir()))
    result = CliRunner().invoke(main, ["transfer", run, "--profile", "moon", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "no built-in reality profile named 'moon'" in result.output
    result = CliRunner().invoke(main, ["transfer", str(tmp_path), "--out", str(tmp_path / "t")])
    assert result.exit_code == 2 and "not a run folder" in result.output


@pytest.mark.parametrize(
    "nominal, perturbed, better, expected",
    [(0.4, 0.3, "higher", 0.75), (2.0, 4.0, "lower", 0.5), (0.0, 0.0, "lower", 1.0), (0.0, 3.0, "lower", 0.0),
     (1.0, 0.0, "lower", math.inf)],
)  # fmt: skip
def test_retained_share(nominal, perturbed, better, expected):
    assert retained(nominal, perturbed, better) == pytest.approx(expected)
