"""marl-robobo transfer, run for real on tiny runs: the tidy table, its retained shares, the
rank correlations, the figure, and where each profile lies against the training ranges."""

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from marl_robobo.cli import _correlation_text, _summary_text, main
from marl_robobo.analysis.transfer import correlation_title, plot_transfer
from marl_robobo.experiments.transfer import rank_correlations, retained, safe_runs, spearman, summary, transfer_run
from marl_robobo.sim.scenario import builtin_dir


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
    for score in ("nominal", "perturbed"):  # each with its bootstrap interval over the episodes
        assert ((table[f"{score}_low"] <= table[score]) & (table[score] <= table[f"{score}_high"])).all()
    assert (table.perturbed_high > table.perturbed_low).any()
    coverage = table[table.measure == "coverage"]
    assert (coverage.retained.round(9) == (coverage.perturbed / coverage.nominal).round(9)).all()
    # A nominal-trained run saw no randomization; the DR runs saw ranges whose centre neither profile sits at.
    assert set(table.position) == {"outside"}
    correlations = pd.read_csv(out / "transfer_correlation.csv")
    assert set(correlations.runs) == {6} and correlations.spearman.between(-1, 1).any()
    assert (out / "transfer.png").stat().st_size > 10_000
    assert "runs at most 2 crashes per 1000 steps on every map" in result.output


def test_a_run_is_safe_when_it_crashes_at_most_twice_per_1000_steps_on_every_map():
    rows = [("a", "walls", 0.5, 1.0), ("a", "maze", 1.5, 2.0), ("b", "walls", 0.0, 2.5), ("b", "maze", 3.0, 0.5),
            ("c", "walls", 0.1, 0.2), ("c", "maze", 0.3, 0.4)]  # fmt: skip
    table = pd.DataFrame([{"protocol": "p", "profile": "robobo_hardware", "run": run, "scenario": scenario,
                           "measure": "crashes_per_1000_steps", "nominal": nominal, "perturbed": perturbed}
                          for run, scenario, nominal, perturbed in rows])  # fmt: skip
    coverage = table.assign(measure="coverage", nominal=9.0, perturbed=9.0)  # no crash rate: not counted
    safe = safe_runs(pd.concat([table, coverage])).loc[("p", "robobo_hardware")]
    assert (safe.runs, safe.safe, safe.safe_nominally) == (3, 2, 2)  # b crashes 2.5 under the profile, 3.0 nominally
    assert safe.median_worst_map == 2.0  # worst maps 2.0, 2.5 and 0.4


def test_transfer_names_a_bad_profile_and_a_folder_that_is_no_run(tiny_runs, tmp_path):
    run = str(next(p for p in tiny_runs.iterdir() if p.is_dir()))
    result = CliRunner().invoke(main, ["transfer", run, "--profile", "moon", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "no built-in reality profile named 'moon'" in result.output
    result = CliRunner().invoke(main, ["transfer", str(tmp_path), "--out", str(tmp_path / "t")])
    assert result.exit_code == 2 and "not a run folder" in result.output
    late = tmp_path / "late.toml"
    late.write_text('name = "late"\n[actuation]\nlatency = 0.5\n')
    result = CliRunner().invoke(main, ["transfer", run, "--profile", str(late), "--out", str(tmp_path / "late")])
    assert result.exit_code == 2 and "actuation.latency: expected a latency shorter than a control step" in result.output
    assert "transfer:" not in result.output  # refused before any run is scored


def test_transfer_of_one_run_says_why_it_has_no_rank_correlation(tiny_runs, tmp_path):
    run = str(next(p for p in tiny_runs.iterdir() if p.is_dir()))
    result = CliRunner().invoke(main, ["transfer", run, "--profile", "robobo_hardware", "--episodes", "1", "--steps", "20",
                                       "--out", str(tmp_path / "one")])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "across runs: none (it needs 3 runs of a task with some spread; the most here: 1)" in result.output
    assert pd.read_csv(tmp_path / "one" / "transfer_correlation.csv").spearman.isna().all()


def test_the_printed_rank_correlations_say_why_some_are_nan():
    rows = [{"task": "predator_prey", "profile": "stress", "scenario": "arena", "run": run, "measure": measure,
             "nominal": nominal, "perturbed": perturbed}
            for run, rate, steps in (("a", 0.9, 80.0), ("b", 0.8, 95.0), ("c", 1.0, 60.0))
            for measure, nominal, perturbed in (("capture_rate", 1.0, rate), ("time_to_capture", steps, steps * 1.5))]  # fmt: skip
    correlations = rank_correlations(pd.DataFrame(rows))
    text = _correlation_text(correlations)
    assert correlations.set_index("measure").spearman.isna().to_dict() == {"capture_rate": True, "time_to_capture": False}
    assert "time_to_capture" in text and "1.0" in text  # the correlation that is a number, printed
    assert text.endswith("(NaN: under 3 runs, or one side's scores all equal, as when every table catches every prey)")
    assert "NaN:" not in _correlation_text(correlations[correlations.spearman.notna()])
    none = _correlation_text(correlations[correlations.spearman.isna()])
    assert none.endswith(": none (it needs 3 runs of a task with some spread; the most here: 3)")


def test_the_printed_medians_say_what_an_infinite_share_is():
    # Crashes per 1000 steps, run by run (nominal, under the profile): two of three runs crash nominally and never under it.
    rows = [{"protocol": "p", "profile": "robobo_hardware", "scenario": "oa_maze", "measure": "crashes_per_1000_steps",
             "nominal": nominal, "perturbed": perturbed, "retained": retained(nominal, perturbed, "lower")}
            for nominal, perturbed in ((0.5, 0.0), (1.0, 0.0), (1.0, 2.0))]  # fmt: skip
    medians = summary(pd.DataFrame(rows))
    assert medians.retained.tolist() == [math.inf]
    assert _summary_text(medians).endswith("a median is inf where half the runs or more are)")
    finite = summary(pd.DataFrame(rows[1:]).assign(perturbed=2.0, retained=0.5))
    assert _summary_text(finite) == "median over runs:\n" + finite.to_string()


def test_a_table_is_scored_as_its_protocol_evaluates_it_or_at_the_epsilon_given(tiny_runs, tmp_path):
    # A protocol whose evaluation dithers (as foraging_general's does) is scored dithering.
    protocol = tmp_path / "dithering.toml"
    text = (builtin_dir() / "protocols" / "obstacle_avoidance.toml").read_text()
    protocol.write_text(text.replace('name = "obstacle_avoidance"', 'name = "dithering"').replace("[evaluation]", "[evaluation]\nepsilon = 0.25"))
    runner = CliRunner()
    result = runner.invoke(main, ["train", str(protocol), "--epochs", "1", "--steps", "30", "--out", str(tmp_path), "--no-evaluate"])
    assert result.exit_code == 0, result.output
    dithering = transfer_run(tmp_path / "dithering__seed0", ["robobo_hardware"], 2, 60)
    assert set(dithering.epsilon) == {0.25}
    greedy = transfer_run(tmp_path / "dithering__seed0", ["robobo_hardware"], 2, 60, epsilon=0.0)
    assert set(greedy.epsilon) == {0.0}
    assert not np.allclose(greedy.nominal, dithering.nominal)  # random actions at a quarter of the steps go elsewhere
    # The same run from the command line, told another epsilon.
    out = tmp_path / "transfer"
    result = runner.invoke(main, ["transfer", str(tmp_path / "dithering__seed0"), "--profile", "robobo_hardware", "--episodes", "2",
                                  "--steps", "60", "--epsilon", "0", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    pd.testing.assert_frame_equal(pd.read_csv(out / "transfer.csv"), greedy.assign(run=greedy.run.astype(str)), check_dtype=False)


def test_transfer_refuses_an_epsilon_for_a_chase(tmp_path):
    runner = CliRunner()
    result = runner.invoke(main, ["train", "predator_prey", "--epochs", "1", "--steps", "20", "--out", str(tmp_path), "--no-evaluate"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(main, ["transfer", str(tmp_path / "predator_prey__seed0"), "--epsilon", "0.1", "--out", str(tmp_path / "t")])
    assert result.exit_code == 2 and "predator-prey tables are evaluated greedily" in result.output


@pytest.mark.parametrize(
    "nominal, perturbed, better, expected",
    [(0.4, 0.3, "higher", 0.75), (2.0, 4.0, "lower", 0.5), (0.0, 0.0, "lower", 1.0), (0.0, 3.0, "lower", 0.0),
     (1.0, 0.0, "lower", math.inf)],
)  # fmt: skip
def test_retained_share(nominal, perturbed, better, expected):
    assert retained(nominal, perturbed, better) == pytest.approx(expected)


def test_the_figure_says_why_a_panel_has_no_rank_correlation():
    """A panel where every perturbed score is equal (every table catches under the profile) or
    with under 3 tables has no Spearman; its title says which, rather than 'nan'."""
    rows = [{"run": f"r{i}", "task": "predator_prey", "protocol": "p", "scenario": "s", "profile": profile,
             "measure": "capture_rate", "better": "higher", "nominal": nominal, "perturbed": perturbed, "episodes": 20}
            for profile, pairs in (("equal", [(0.9, 1.0), (1.0, 1.0), (0.95, 1.0)]), ("ranked", [(0.9, 0.8), (1.0, 0.9), (0.95, 0.7)]),
                                   ("two", [(0.9, 0.8), (1.0, 0.9)]))
            for i, (nominal, perturbed) in enumerate(pairs)]  # fmt: skip
    table = pd.DataFrame(rows)
    assert np.isnan(spearman(table.nominal[:3], table.perturbed[:3])) and spearman(table.nominal[3:6], table.perturbed[3:6]) == 0.5
    figure = plot_transfer(table)
    titles = [ax.get_title() for ax in figure.axes]
    plt.close(figure)
    assert titles == ["capture_rate (higher is better)\nunder equal\nno Spearman (a side's scores all equal)",
                      "capture_rate (higher is better)\nunder ranked\nSpearman 0.50 across runs",
                      "capture_rate (higher is better)\nunder two\nno Spearman (under 3 runs)"]  # fmt: skip


def test_the_figure_ranks_runs_map_by_map_as_the_correlation_table_does():
    """Points on different maps are not ranked together: here each map ranks its three runs
    backwards under the profile, and pooled the maps' own levels would read as a correlation."""
    levels = {"easy": 0.8, "middling": 0.5, "hard": 0.2}
    rows = [{"run": f"r{i}", "task": "obstacle_avoidance", "protocol": "p", "scenario": scenario, "profile": "robobo_hardware",
             "measure": "coverage", "better": "higher", "nominal": level + 0.01 * i, "perturbed": level - 0.01 * i, "episodes": 20}
            for scenario, level in levels.items() for i in range(3)]  # fmt: skip
    table = pd.DataFrame(rows)
    assert spearman(table.nominal, table.perturbed) == pytest.approx(0.8)  # pooled over maps
    correlations = rank_correlations(table)
    assert correlations.spearman.tolist() == [-1.0, -1.0, -1.0]
    assert correlation_title(table) == "Spearman per map: -1.00 to -1.00, median -1.00"
    table.loc[table.scenario == "easy", "perturbed"] = 0.5  # one map's scores all equal: no Spearman there
    assert correlation_title(table) == "Spearman per map: -1.00 to -1.00, median -1.00 (2 of 3 maps)"
    figure = plot_transfer(table)
    assert figure.axes[0].get_title().endswith("(2 of 3 maps)")
    assert [text.get_text() for text in figure.legends[0].get_texts()] == list(levels)  # a marker per map
    plt.close(figure)


@pytest.mark.parametrize("backend", ["dask", "ray"])
def test_on_a_cluster_the_command_scores_as_locally(tiny_runs, tmp_path, backend):
    pytest.importorskip({"dask": "dask.distributed", "ray": "ray"}[backend])
    runs = sorted(str(p) for p in tiny_runs.iterdir() if p.is_dir())[:2]
    tables = []
    for where in ("local", backend):
        out = tmp_path / where
        args = ["transfer", *runs, "--profile", "stress", "--episodes", "2", "--steps", "40", "--workers", "2", "--backend", where,
                "--out", str(out)]  # fmt: skip
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
        tables.append((out / "transfer.csv").read_bytes())
    assert tables[0] == tables[1]


def test_a_rerun_takes_the_runs_already_scored_and_scores_only_the_others(tiny_runs, tmp_path):
    runs = sorted(str(p) for p in tiny_runs.iterdir() if p.is_dir())[:2]
    out = tmp_path / "transfer"
    args = ["transfer", *runs, "--profile", "robobo_hardware", "--episodes", "2", "--steps", "40", "--workers", "1", "--out", str(out)]
    first = CliRunner().invoke(main, args)
    assert first.exit_code == 0, first.output
    assert "already scored" not in first.output
    kept = sorted((out / "runs").glob("*.csv"))
    assert len(kept) == 2
    table = (out / "transfer.csv").read_bytes()
    # As after an interruption: one run's rows kept, the other's lost.
    kept[0].unlink()
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0, again.output
    assert "1 of 2 runs already scored" in again.output
    assert (out / "transfer.csv").read_bytes() == table  # the kept rows read back are the rows scored
    assert sorted((out / "runs").glob("*.csv")) == kept
    # Other settings are another scoring: nothing is taken.
    other = CliRunner().invoke(main, [*args[:-2], "--out", str(out), "--seed", "7"])
    assert other.exit_code == 0 and "already scored" not in other.output
    assert len(list((out / "runs").glob("*.csv"))) == 4
    assert (out / "transfer.csv").read_bytes() != table


def test_with_two_prey_the_predators_score_the_share_caught_and_the_time_to_the_last():
    """A chase's measures count the prey as a team, read from evaluate_chase's rows: here one
    episode catches one prey of two (and one predator makes both captures of the other)."""
    from marl_robobo.experiments.measures import episode_measures

    rows = []
    for episode, caught, steps, firsts in [(0, 1, 500, (40.0, math.nan)), (1, 2, 80, (30.0, math.nan))]:
        for agent, first in zip(("predator_0", "predator_1"), firsts):
            rows.append({"scenario": "predator_prey_2v2", "episode": episode, "agent": agent, "role": "predator",
                         "prey_captured": caught, "prey_total": 2, "steps": steps, "steps_to_first_capture": first})  # fmt: skip
        rows.append({"scenario": "predator_prey_2v2", "episode": episode, "agent": "prey_0", "role": "prey",
                     "prey_captured": caught, "prey_total": 2, "steps": 25, "steps_to_first_capture": math.nan})  # fmt: skip
    measures = episode_measures("predator_prey", pd.DataFrame(rows), 500)
    assert measures.capture_rate.tolist() == [0.5, 1.0]
    assert measures.time_to_capture.tolist() == [500, 80]  # a prey left free: the budget; else the last capture's step
