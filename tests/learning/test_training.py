"""Protocols and the training loop: the paper's schedules, resuming, the run directory."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from marl_robobo.experiments.protocols import builtin_protocols, load_protocol
from marl_robobo.experiments.training import train
from marl_robobo.learning import QTable
from marl_robobo.sim import ScenarioError


def test_paper_protocols_are_data():
    oa = load_protocol("obstacle_avoidance")
    assert [s.scenario for s in oa.stages] == ["oa_walls", "oa_obstacles", "oa_maze"]
    assert all(s.epochs == 5 and s.steps == 1000 for s in oa.stages)
    assert [oa.stages[0].epsilon.schedule()(e) for e in range(5)] == [0.6, 0.5, 0.4, 0.3, 0.2]
    fg = load_protocol("foraging")
    assert fg.total_epochs == 10 and fg.stages[0].steps == 1000
    assert fg.stages[0].epsilon.schedule()(9) == pytest.approx(0.1)
    assert (oa.learning.alpha, oa.learning.gamma) == (0.1, 0.9)


def test_bad_protocol_files_name_the_key(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('name = "p"\ntask = "juggling"\n[[stages]]\nscenario = "oa_walls"\nepochs = 1\nsteps = 10\n')
    with pytest.raises(ScenarioError, match="task: expected one of"):
        load_protocol(path)
    with pytest.raises(KeyError, match="obstacle_avoidance"):
        load_protocol("no_such_protocol")


def tiny(name="obstacle_avoidance"):
    return load_protocol(name).scaled(epochs=2, steps=30)


def test_training_writes_the_run_directory(tmp_path):
    metrics = train(tiny(), seed=3, out_dir=tmp_path, progress=False)
    assert len(metrics) == 6 and list(metrics.epsilon[:2]) == [0.6, 0.5]
    assert set(metrics.scenario) == {"oa_walls", "oa_obstacles", "oa_maze"}
    on_disk = pd.read_csv(tmp_path / "metrics.csv")
    assert list(on_disk.columns) == list(metrics.columns) and len(on_disk) == 6
    table = QTable.load(tmp_path / "q_table.json")
    assert table.task == "obstacle_avoidance" and table.hyperparameters["alpha"] == 0.1
    assert json.loads((tmp_path / "config.json").read_text())["seed"] == 3


def test_resume_after_an_interruption_ends_as_an_uninterrupted_run(tmp_path):
    whole = train(tiny("foraging"), seed=5, out_dir=tmp_path / "whole", progress=False)
    train(tiny("foraging"), seed=5, out_dir=tmp_path / "cut", progress=False, stop_after=1)
    checkpoint = json.loads((tmp_path / "cut" / "checkpoint.json").read_text())
    assert (checkpoint["completed_epochs"], checkpoint["agents"], len(checkpoint["metrics"])) == (1, ["agent"], 1)
    resumed = train(tiny("foraging"), seed=5, out_dir=tmp_path / "cut", progress=False)
    pd.testing.assert_frame_equal(whole, resumed)
    a, b = (QTable.load(tmp_path / d / "q_table.json").values for d in ("whole", "cut"))
    assert np.array_equal(a, b)


def test_sarsa_lambda_trains_and_resumes_bit_for_bit(tmp_path):
    base = tiny("foraging")
    protocol = dataclasses.replace(base, learning=dataclasses.replace(base.learning, algorithm="sarsa", trace_decay=0.9))
    whole = train(protocol, seed=5, out_dir=tmp_path / "whole", progress=False)
    train(protocol, seed=5, out_dir=tmp_path / "cut", progress=False, stop_after=1)
    resumed = train(protocol, seed=5, out_dir=tmp_path / "cut", progress=False)
    pd.testing.assert_frame_equal(whole, resumed)
    a, b = (QTable.load(tmp_path / d / "q_table.json") for d in ("whole", "cut"))
    assert np.array_equal(a.values, b.values) and a.hyperparameters["trace_decay"] == 0.9
    one_step = train(dataclasses.replace(protocol, learning=dataclasses.replace(protocol.learning, trace_decay=0.0)), seed=5,
                     out_dir=tmp_path / "one_step", progress=False)  # fmt: skip
    assert len(one_step) == len(whole)
    assert not np.array_equal(a.values, QTable.load(tmp_path / "one_step" / "q_table.json").values)


def test_resuming_another_configuration_is_refused(tmp_path):
    train(tiny(), seed=0, out_dir=tmp_path, progress=False, stop_after=1)
    with pytest.raises(ValueError, match="another configuration"):
        train(tiny(), seed=1, out_dir=tmp_path, progress=False)


def test_same_seed_same_run(tmp_path):
    a = train(tiny(), seed=2, out_dir=tmp_path / "a", progress=False)
    b = train(tiny(), seed=2, out_dir=tmp_path / "b", progress=False)
    pd.testing.assert_frame_equal(a, b)


def test_predator_prey_resume_keeps_every_agents_table(tmp_path):
    protocol = load_protocol("predator_prey_cotrain").scaled(epochs=3, steps=20)
    whole = train(protocol, seed=1, out_dir=tmp_path / "whole", progress=False)
    train(protocol, seed=1, out_dir=tmp_path / "cut", progress=False, stop_after=2)
    resumed = train(protocol, seed=1, out_dir=tmp_path / "cut", progress=False)
    pd.testing.assert_frame_equal(whole, resumed)
    for agent in ("predator_0", "prey_0"):
        a, b = (QTable.load(tmp_path / d / f"q_table_{agent}.json").values for d in ("whole", "cut"))
        assert np.array_equal(a, b)


@pytest.mark.parametrize("name", builtin_protocols())
def test_every_builtin_protocol_loads_and_trains(name, tmp_path):
    protocol = load_protocol(name)
    assert protocol.description and protocol.evaluation.scenarios
    small = protocol.scaled(epochs=1, steps=10)
    # Refinement kept, on a smaller scale: every rollout on a generated map draws a fresh map.
    refine = small.refine
    polish = dataclasses.replace(refine.polish, rounds=min(refine.polish.rounds, 1), starts=min(refine.polish.starts, 2))
    small = dataclasses.replace(small, refine=dataclasses.replace(refine, restarts=min(refine.restarts, 2), rounds=min(refine.rounds, 1),
                                                                  starts=min(refine.starts, 2), polish=polish))  # fmt: skip
    metrics = train(small, seed=0, out_dir=tmp_path, progress=False)
    assert len(metrics) >= len(protocol.stages)


def test_avoidance_by_run_judges_each_run_on_its_worst_map():
    from marl_robobo.experiments.evaluation import avoidance_by_run

    rows = []
    for run, maze_crashes in [(0, 1), (1, 5)]:
        for scenario, random_cov, learned_cov in [("oa_maze", 0.10, 0.20), ("oa_walls", 0.20, 0.25)]:
            rows.append({"policy": "random", "run": run, "scenario": scenario, "crashes_per_1000_steps": 40.0, "coverage": random_cov})
            crashes = maze_crashes if scenario == "oa_maze" else 0
            for episode_crashes in (crashes - 1, crashes + 1):  # two episodes, mean `crashes`
                rows.append({"policy": "learned", "run": run, "scenario": scenario,
                             "crashes_per_1000_steps": float(episode_crashes), "coverage": learned_cov})  # fmt: skip
    runs = avoidance_by_run(pd.DataFrame(rows))
    assert runs[("crashes per 1000 steps", "oa_maze")].tolist() == [1.0, 5.0]
    assert runs[("coverage / random", "oa_maze")].tolist() == [2.0, 2.0]
    assert runs[("coverage / random", "oa_walls")].tolist() == [1.25, 1.25]
    assert runs["verdict", "safe"].tolist() == [True, False]
    assert runs["verdict", "explores"].tolist() == [False, False]  # 1.25 times random on oa_walls is not 1.5
    assert avoidance_by_run(pd.DataFrame(rows), coverage_factor=1.2)["verdict", "explores"].tolist() == [True, True]
