"""Rollout refinement of a greedy policy, on the real simulator."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from marl_robobo.analysis import load_runs
from marl_robobo.envs.single_agent import ObstacleAvoidanceEnv
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.refinement import PolicyScorer, refine
from marl_robobo.experiments.training import train
from marl_robobo.learning import QTable
from marl_robobo.sim import ScenarioError
from marl_robobo.tasks.actions import MOVE_ACTIONS
from marl_robobo.tasks.single import OA_STATES

ACTIONS = [a.name for a in MOVE_ACTIONS]
EXPLORE_ENV = load_protocol("obstacle_avoidance_explore").env


def indices(policy: list[str]) -> list[int]:
    return [ACTIONS.index(a) for a in policy]


def table_of(policy: list[str]) -> QTable:
    """A table whose greedy policy is ``policy`` (an action name per state, in OA_STATES order)."""
    values = np.zeros((len(OA_STATES), len(ACTIONS)))
    values[np.arange(len(OA_STATES)), indices(policy)] = 1.0
    return QTable("obstacle_avoidance", OA_STATES, ACTIONS, values)


AVOIDING = ["back_left", "up_right", "up_left", "forwards", "forwards", "forwards", "forwards"]
REVERSING = AVOIDING[:-1] + ["backwards"]  # backs slowly through free space


def scorer(starts: int = 2, steps: int = 150) -> PolicyScorer:
    envs = [ObstacleAvoidanceEnv("oa_walls", max_steps=steps, **EXPLORE_ENV)]
    return PolicyScorer(envs, list(range(starts)), steps, crash_cost=0.5)


def test_refinement_drives_forwards_through_free_space():
    score = scorer()
    refined, rows = refine([table_of(REVERSING)], score, rounds=1)
    greedy = refined.greedy_policy()
    assert greedy["nothing"] == "forwards"
    assert refined.metadata["refined"]["score"] > score(table_of(REVERSING).values.argmax(axis=1))
    # every state's row holds the scores of its six one-state variants, the best one unique
    assert len(rows[rows.phase == "round"]) == len(OA_STATES) * len(ACTIONS)
    for row in refined.values:
        assert np.count_nonzero(row == row.max()) == 1


def test_the_best_restart_goes_on_unchanged_without_rounds():
    refined, rows = refine([table_of(REVERSING), table_of(AVOIDING)], scorer(), rounds=0)
    assert refined.metadata["refined"]["from_restart"] == 1
    assert np.array_equal(refined.values, table_of(AVOIDING).values)
    assert list(rows.phase) == ["restart", "restart"]


@pytest.mark.parametrize("target", [float("-inf"), float("inf")])
def test_restarts_climb_from_the_best_until_one_reaches_the_target(target):
    score = scorer()
    tables = [table_of(REVERSING), table_of(AVOIDING)]  # AVOIDING scores higher before climbing
    refined, rows = refine(tables, score, rounds=1, target=target)
    info = refined.metadata["refined"]
    climbed = list(dict.fromkeys(rows[rows.phase == "round"].restart))
    assert climbed == ([1] if target < 0 else [1, 0])
    assert info["score"] == max(info["refined_scores"].values()) == score(refined.values.argmax(axis=1))
    assert info["from_restart"] == int(max(info["refined_scores"], key=info["refined_scores"].get))
    for k, after in info["refined_scores"].items():
        assert after >= info["restart_scores"][int(k)]


def test_foraging_policies_score_by_how_fast_they_eat():
    from marl_robobo.envs.single_agent import ForagingEnv

    score = PolicyScorer([ForagingEnv(max_steps=200, food_reward=100.0)], [0, 1], 200, crash_cost=0.5)
    turn = ["up_left", "forwards", "up_right"]
    seek = turn + turn + ["forwards", "up_right", "up_left", "up_left", "up_right", "up_left"]  # drives into food
    hover = seek[:6] + ["back_left", "back_left", "back_right"] + seek[9:]  # backs off what the IRs see close
    assert score(indices(seek)) > score(indices(hover)) > 1 > score(indices(["backwards"] * 12))


def tiny_refined():
    protocol = load_protocol("obstacle_avoidance_refined").scaled(epochs=1, steps=30)
    return dataclasses.replace(protocol, refine=dataclasses.replace(protocol.refine, restarts=2, rounds=1, starts=1))


def test_a_refined_run_resumes_as_an_uninterrupted_one(tmp_path):
    whole = train(tiny_refined(), seed=4, out_dir=tmp_path / "whole", progress=False)
    assert sorted(whole.restart.unique()) == [0, 1] and set(whole.seed) == {4}
    cut = train(tiny_refined(), seed=4, out_dir=tmp_path / "cut", progress=False, stop_after=4)  # inside restart 1
    assert len(cut) == 4 and not (tmp_path / "cut" / "q_table.json").exists()
    resumed = train(tiny_refined(), seed=4, out_dir=tmp_path / "cut", progress=False)
    pd.testing.assert_frame_equal(whole, resumed)
    a, b = (QTable.load(tmp_path / d / "q_table.json") for d in ("whole", "cut"))
    assert np.array_equal(a.values, b.values) and a.metadata["refined"] == b.metadata["refined"]
    assert (tmp_path / "whole" / "refine.csv").read_text() == (tmp_path / "cut" / "refine.csv").read_text()
    assert json.loads((tmp_path / "cut" / "checkpoint.json").read_text())["refined"]
    assert len(load_runs(tmp_path / "whole")) == len(whole)  # the restarts' own metrics are not counted twice
    # restart 0 is the plain protocol's run with the same seed
    plain = dataclasses.replace(tiny_refined(), refine=dataclasses.replace(tiny_refined().refine, restarts=1, rounds=0))
    alone = train(plain, seed=4, out_dir=tmp_path / "plain", progress=False)
    pd.testing.assert_frame_equal(alone, whole[whole.restart == 0].drop(columns="restart"))


def test_refinement_is_refused_for_predator_prey(tmp_path):
    path = tmp_path / "chase.toml"
    path.write_text('name = "x"\ntask = "predator_prey"\n[[stages]]\nscenario = "predator_prey"\nepochs = 1\nsteps = 5\n'
                    "[refine]\nrestarts = 2\n")  # fmt: skip
    with pytest.raises(ScenarioError, match="refine"):
        load_protocol(path)
