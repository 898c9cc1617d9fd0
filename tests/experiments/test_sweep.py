"""Sweeps: settings parsed and resolved, a grid of runs crossed with seeds into one tidy table,
a failed run recorded without stopping the rest, a rerun that skips finished runs, and the same
table from a real Dask cluster as from local processes."""

import json
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from marl_robobo.cli import main
from marl_robobo.experiments.measures import evaluate_tables, task_scores
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.runs import load_tables
from marl_robobo.experiments.sweep import apply_settings, parse_seeds, parse_values, resolve_key, settings_grid, sweep

OA = load_protocol("obstacle_avoidance")
AXES = {"alpha": [0.05, 0.2], "env.ir_threshold": [8, 20]}
TINY = {"epochs": 1, "steps": 25, "episodes": 1, "evaluate": ["oa_walls", "oa_obstacles"]}


def test_values_seeds_and_keys():
    assert parse_values("0.05, 2,true,front") == [0.05, 2, True, "front"]
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    with pytest.raises(ValueError, match="seeds"):
        parse_seeds("three")
    assert resolve_key(OA, "alpha") == "learning.alpha" and resolve_key(OA, "env.ir_threshold") == "env.ir_threshold"
    assert resolve_key(OA, "epsilon.start") == "stages.epsilon.start"
    with pytest.raises(KeyError, match="ambiguous"):
        resolve_key(OA, "steps")  # stages.steps, refine.steps, evaluation.steps
    with pytest.raises(KeyError, match="no protocol field or env option 'gamma_ray'"):
        resolve_key(OA, "gamma_ray")


def test_settings_apply_to_every_stage_and_are_validated():
    spec = apply_settings(OA, {"stages.epsilon.start": 0.3, "env.ir_threshold": 12.0, "learning.alpha": 0.5})
    assert {s.epsilon.start for s in spec.stages} == {0.3} and spec.env["ir_threshold"] == 12.0 and spec.learning.alpha == 0.5
    with pytest.raises(ValueError, match="learning.alpha: expected a number"):
        apply_settings(OA, {"learning.alpha": "fast"})
    assert len(settings_grid({"a": [1, 2, 3], "b": [4, 5]})) == 6
    assert settings_grid({"a": [1, 2, 3], "b": [4, 5]}, random=4) == settings_grid({"a": [1, 2, 3], "b": [4, 5]}, random=4)


def test_a_sweep_writes_one_row_per_run_and_a_rerun_skips_finished_runs(tmp_path):
    table = sweep(OA, AXES, [0, 1], tmp_path, workers=2, progress=False, **TINY)
    assert len(table) == 8 and set(table.status) == {"ok"}
    assert {"learning.alpha", "env.ir_threshold", "seed", "crashes_per_1000_steps", "coverage",
            "coverage@oa_walls", "crashes_per_1000_steps@oa_obstacles"} <= set(table.columns)  # fmt: skip
    assert pd.read_csv(tmp_path / "sweep.csv").shape == table.shape
    checkpoints = sorted(tmp_path.glob("runs/*/checkpoint.json"))
    assert len(checkpoints) == 8
    stamps = [p.stat().st_mtime_ns for p in checkpoints]
    again = sweep(OA, AXES, [0, 1], tmp_path, workers=1, progress=False, **TINY)
    assert [p.stat().st_mtime_ns for p in checkpoints] == stamps  # nothing was trained again
    pd.testing.assert_frame_equal(again, table)


def test_a_sweep_scores_each_table_as_its_protocols_evaluation_runs_it(tmp_path):
    table = sweep(OA, {"evaluation.epsilon": [0.0, 0.5]}, [0], tmp_path, workers=1, progress=False, **TINY)
    assert set(table.status) == {"ok"}
    for _, row in table.iterrows():  # the same table (one seed, one training), greedy and dithering
        direct = evaluate_tables("obstacle_avoidance", load_tables(row.run), TINY["evaluate"], 1, 25, 1000, dict(OA.env),
                                 row["evaluation.epsilon"])  # fmt: skip
        for (scenario, measure), value in task_scores("obstacle_avoidance", direct, 25).items():
            assert row[f"{measure}@{scenario}"] == pytest.approx(value)
        kept = json.loads((Path(row.run) / "sweep_evaluation.json").read_text())["evaluation"]
        assert kept.get("epsilon", 0.0) == row["evaluation.epsilon"]
    greedy, dithering = table.sort_values("evaluation.epsilon").coverage
    assert greedy != dithering


def test_a_failed_run_is_recorded_and_the_others_finish(tmp_path, monkeypatch):
    import marl_robobo.experiments.sweep as sweeps

    real = sweeps.train

    def train(protocol, *args, **kwargs):  # a run that breaks at run time, as a full disk would
        if protocol.env.get("reverse_speed") == 40:
            raise OSError(28, "No space left on device")
        return real(protocol, *args, **kwargs)

    monkeypatch.setattr(sweeps, "train", train)
    table = sweep(load_protocol("obstacle_avoidance_explore"), {"env.reverse_speed": [30, 40]}, [0], tmp_path, workers=1,
                  progress=False, **TINY)  # fmt: skip
    failed = table[table.status == "failed"]
    assert len(failed) == 1 and failed["env.reverse_speed"].item() == 40
    assert "No space left on device" in failed.error.item()
    assert table[table.status == "ok"].coverage.notna().all()


def test_a_setting_the_protocol_refuses_fails_before_any_run(tmp_path):
    with pytest.raises(ValueError, match="reverse speed must be a wheel command in 1..100"):
        sweep(load_protocol("obstacle_avoidance_explore"), {"env.reverse_speed": [30, 0]}, [0], tmp_path, progress=False, **TINY)
    assert not (tmp_path / "runs").exists()


def test_a_dask_cluster_gives_the_local_table(tmp_path):
    pytest.importorskip("dask.distributed")
    local = sweep(OA, AXES, [0, 1], tmp_path / "local", workers=2, progress=False, **TINY)
    dask = sweep(OA, AXES, [0, 1], tmp_path / "dask", workers=2, backend="dask", progress=False, **TINY)
    columns = [c for c in local.columns if c != "run"]
    pd.testing.assert_frame_equal(local[columns], dask[columns])


def test_the_sweep_command(tmp_path):
    result = CliRunner().invoke(main, ["sweep", "obstacle_avoidance", "--set", "alpha=0.05,0.2", "--seeds", "0-1",
                                       "--epochs", "1", "--steps", "25", "--episodes", "1", "--evaluate", "oa_walls",
                                       "--out", str(tmp_path), "--workers", "2"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "4 of 4 runs finished" in result.output and (tmp_path / "sweep.png").stat().st_size > 10_000
    bad = CliRunner().invoke(main, ["sweep", "obstacle_avoidance", "--set", "gamma_ray=1", "--out", str(tmp_path)])
    assert bad.exit_code == 2 and "no protocol field or env option 'gamma_ray'" in bad.output


def test_a_ray_cluster_gives_the_local_table(tmp_path):
    pytest.importorskip("ray")
    local = sweep(OA, {"alpha": [0.05]}, [0, 1], tmp_path / "local", workers=2, progress=False, **TINY)
    ray = sweep(OA, {"alpha": [0.05]}, [0, 1], tmp_path / "ray", workers=2, backend="ray", progress=False, **TINY)
    columns = [c for c in local.columns if c != "run"]
    pd.testing.assert_frame_equal(local[columns], ray[columns])


def test_parallel_jobs_see_the_callers_working_directory(tmp_path, monkeypatch):
    """A worker pool outlives the call that started it; relative paths in a later call, made
    from another folder, still mean that folder."""
    from pathlib import Path

    from marl_robobo.experiments.engine import run_jobs

    for name in ("first", "second"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "marker.txt").write_text(name)
        monkeypatch.chdir(tmp_path / name)
        assert run_jobs(Path.read_text, [(Path("marker.txt"),)] * 2, workers=2, progress=False) == [name, name]
