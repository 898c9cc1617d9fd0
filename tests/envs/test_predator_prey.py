"""Predator-prey: PettingZoo's own API and seed tests, states, capture, scripted prey."""

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from marl_robobo.cli import main
from marl_robobo.envs import predator_prey_v0
from marl_robobo.sim import World, load_scenario
from marl_robobo.sim.scenario import PoseSpec, RobotSpec
from marl_robobo.tasks.controllers import Evasive, Wanderer

BASE = load_scenario("predator_prey")
LEARNING = load_scenario("predator_prey_learning")
TWO_V_TWO = load_scenario("predator_prey_2v2")


def with_robots(*robots, scenario=BASE):
    return dataclasses.replace(scenario, robots=tuple(robots), cylinders=())


@pytest.mark.parametrize("scenario", [BASE, LEARNING, TWO_V_TWO], ids=["1v1-scripted", "1v1-learning", "2v2"])
def test_pettingzoo_parallel_api_and_seed_tests(scenario):
    parallel_api_test(predator_prey_v0.parallel_env(scenario=scenario), num_cycles=200)
    parallel_seed_test(lambda: predator_prey_v0.parallel_env(scenario=scenario), num_cycles=100)


def test_pettingzoo_aec_api_test():
    api_test(predator_prey_v0.env(scenario=LEARNING), num_cycles=100)
    assert predator_prey_v0.raw_env().metadata["name"] == "predator_prey_v0"


def test_agents_spaces_and_scripted_prey():
    env = predator_prey_v0.parallel_env()
    assert env.possible_agents == ["predator_0"]  # the wanderer prey is driven by the environment
    assert env.observation_space("predator_0") is env.observation_space("predator_0")
    env2 = predator_prey_v0.parallel_env(scenario=TWO_V_TWO)
    assert env2.possible_agents == ["predator_0", "predator_1", "prey_0"]
    assert env2.action_space("prey_0").n == 6


def test_the_readme_loop_runs_to_the_end():
    env = predator_prey_v0.parallel_env(max_cycles=50)
    observations, infos = env.reset(seed=0)
    steps = 0
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
    assert 1 <= steps <= 50


def facing(dx, dy=0.0, prey_controller="stationary", prey_heading=0.0):
    predator = RobotSpec("predator_0", "yellow", "predator", PoseSpec(0.5, 1.0, 0.0))
    prey = RobotSpec("prey_0", "red", "prey", PoseSpec(0.5 + dx, 1.0 + dy, prey_heading), controller=prey_controller)
    return with_robots(predator, prey)


@pytest.mark.parametrize(
    "dx, dy, expected",
    [(1.2, 0.0, "prey_far_centre"), (1.2, 0.45, "prey_far_left"), (1.2, -0.45, "prey_far_right"),
     (0.45, 0.0, "prey_close_centre"), (0.45, 0.2, "prey_close_left")],
)  # fmt: skip
def test_predator_states_on_hand_placed_scenes(dx, dy, expected):
    env = predator_prey_v0.parallel_env(scenario=facing(dx, dy))
    env.reset(seed=0)
    assert env.describe("predator_0")["state_name"] == expected


def test_a_learning_prey_sees_the_predator_in_its_own_table():
    env = predator_prey_v0.parallel_env(scenario=facing(1.0, prey_controller="learning", prey_heading=180.0))
    env.reset(seed=0)
    assert env.describe("prey_0")["state_name"] == "predator_far_centre"


def test_capture_is_contact_and_ends_the_episode():
    env = predator_prey_v0.parallel_env(scenario=facing(0.5))
    env.reset(seed=0)
    for step in range(1, 40):
        _, rewards, terminations, _, infos = env.step({"predator_0": 0})  # forwards into the stationary prey
        if terminations["predator_0"]:
            break
    assert infos["predator_0"]["captures"] == 1 and env.captured == 1 and env.agents == []
    assert 3 <= step < 20


def test_a_caught_prey_leaves_the_arena_and_the_predators_chase_the_other():
    """2v2 with Braitenberg predators (they steer to the largest red blob) and the learning
    prey driving forwards: a prey caught is out of the arena from the next step (it does not
    move, and nothing touches it), so the predators go on to the other. While a caught prey
    stayed, a predator kept driving at it, and both prey were caught in 5 of these 10 episodes."""
    from marl_robobo.experiments.policies import chase_drivers

    env = predator_prey_v0.parallel_env(scenario=TWO_V_TWO, max_cycles=500)
    both = 0
    for seed in range(10):
        observations, infos = env.reset(seed=seed)
        drivers, rng = chase_drivers(env, "braitenberg"), np.random.default_rng(0)
        caught, where = set(), {}
        while env.agents:
            actions = {a: drivers[a].act(int(observations[a]), infos[a], rng) if a in drivers else 0 for a in env.agents}
            observations, _, _, _, infos = env.step(actions)
            assert env.world.taken_out == caught  # those caught in earlier steps
            for prey, pose in where.items():
                assert np.array_equal(env.world.poses[prey], pose)
                assert all(prey not in pair for pair in env.world.events.robot_contacts)
            caught = set(env.captured_robots)
            where.update({prey: env.world.poses[prey].copy() for prey in caught if prey not in where})
        both += env.captured == 2
    assert both >= 8, both


def test_predator_terms_for_capture_walls_and_obstacles():
    options = {"capture_reward": 1000.0, "collision_reward": -20.0, "obstacle_reward": -10.0}
    predator = RobotSpec("predator_0", "yellow", "predator", PoseSpec(0.2, 1.0, 180.0))  # facing the wall at x = 0
    prey = RobotSpec("prey_0", "red", "prey", PoseSpec(1.8, 1.0, 0.0), controller="stationary")  # behind it
    env = predator_prey_v0.parallel_env(scenario=with_robots(predator, prey), **options)
    env.reset(seed=0)
    seen = []
    for _ in range(30):
        _, rewards, _, _, infos = env.step({"predator_0": 0})
        described = env.describe("predator_0")
        terms = {k.removeprefix("reward_"): v for k, v in infos["predator_0"].items() if k.startswith("reward_")}
        assert terms == described["reward_terms"]
        seen.append((described["state_name"], terms, rewards["predator_0"]))
        assert infos["predator_0"]["touching"] == (terms["collision"] != 0.0)  # the contact the collision term pays
    in_front = [terms for state, terms, _ in seen if state == "object_front"]
    assert in_front and all(terms["obstacle"] == -10.0 for terms in in_front)
    assert all(terms["obstacle"] == 0.0 for state, terms, _ in seen if not state.startswith("object"))
    assert seen[-1][1]["collision"] == -20.0  # pushed against the wall by now
    assert seen[-1][2] == sum(seen[-1][1].values()) == -10.0 - 10.0 - 20.0
    assert seen[0][1]["collision"] == 0.0

    env = predator_prey_v0.parallel_env(scenario=facing(0.5), **options)
    env.reset(seed=0)
    while env.agents:
        _, rewards, _, _, infos = env.step({"predator_0": 0})
    assert infos["predator_0"]["reward_capture"] == 1000.0 and rewards["predator_0"] > 1000.0


def test_learning_prey_is_penalised_when_captured():
    env = predator_prey_v0.parallel_env(scenario=facing(0.5, prey_controller="learning", prey_heading=180.0))
    env.reset(seed=0)
    for _ in range(40):
        _, rewards, terminations, _, infos = env.step({"predator_0": 0, "prey_0": 3})  # prey reverses: no escape
        if terminations["prey_0"]:
            break
    assert terminations["prey_0"] and infos["prey_0"]["reward_captured"] == -50.0
    assert infos["prey_0"]["reward_survive"] == 0.0


def test_wanderer_turns_away_from_a_wall():
    sc = with_robots(RobotSpec("r", start=PoseSpec(1.75, 1.0, 0.2)), scenario=load_scenario("oa_walls"))
    world = World(sc, seed=0)
    world.reset()
    wanderer = Wanderer.level(3)
    rng = np.random.default_rng(0)
    for _ in range(40):
        world.set_wheels(0, *wanderer.act(world.ir().readings[0], None, rng))
        events = world.step()
        assert not events.contacts[0]
    heading = world.poses[0, 2]
    assert np.cos(heading) < 0.5  # no longer facing the east wall


def test_evasive_prey_turns_away_from_a_predator_it_sees():
    env = predator_prey_v0.parallel_env(scenario=facing(1.0, 0.1, prey_controller="evasive", prey_heading=180.0))
    env.reset(seed=0)
    prey = env.prey[0]
    start = env.world.poses[prey, 2]
    for _ in range(4):
        env.step({"predator_0": 3})  # the predator backs off
    # Facing -x from (1.5, 1.1), the prey sees the predator at (0.5, 1.0) ahead and to its left.
    turned = (env.world.poses[prey, 2] - start + np.pi) % (2 * np.pi) - np.pi
    assert turned < -0.3  # it turned right (clockwise), away from the predator
    assert isinstance(env._controllers[prey], Evasive)


def test_same_seed_same_episode_for_every_agent():
    def trace(seed):
        env = predator_prey_v0.parallel_env(scenario=TWO_V_TWO, max_cycles=60)
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out = []
        while env.agents:
            out.append(env.step({a: int(rng.integers(6)) for a in env.agents})[:2])
        return out, env.world.poses.copy()

    (a, pa), (b, pb) = trace(3), trace(3)
    assert a == b and np.array_equal(pa, pb)
    assert not np.array_equal(pa, trace(4)[1])


def test_bad_actions_and_scenarios_are_clear_errors():
    env = predator_prey_v0.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action"):
        env.step({})
    with pytest.raises(ValueError, match="role 'predator' and 'prey'"):
        predator_prey_v0.parallel_env(scenario="oa_walls")
    with pytest.raises(ValueError, match="last_seen_steps must be a whole number of steps >= 1"):
        predator_prey_v0.parallel_env(last_seen_steps=0)


def test_last_seen_steps_reaches_every_robot_of_the_chase():
    """The option is the foraging one (its states are tested there): with it, a predator that
    lost the prey is in "nothing" again after k steps, never without it."""
    def states(**options):
        env = predator_prey_v0.parallel_env(scenario="gen_chase", **options)
        observations, _ = env.reset(seed=1)
        seen, rng = [], np.random.default_rng(0)
        for _ in range(300):
            observations, *_ = env.step({a: int(rng.integers(6)) for a in env.agents})
            if not env.agents:
                break
            seen += [env.unwrapped.task.predator_states[int(observations["predator_0"])]]
        return seen, env.unwrapped.controller_record("predator_0")["target"]

    paper, paper_record = states()
    expiring, record = states(last_seen_steps=3)
    first = next(i for i, s in enumerate(paper) if s.startswith("prey"))
    assert "nothing" not in paper[first:] and "nothing" in expiring[first:]
    assert paper_record["last_seen_steps"] is None and record["last_seen_steps"] == 3


def test_tiny_cotraining_run_through_the_cli(tmp_path):
    result = CliRunner().invoke(
        main, ["train", "predator_prey_alternating", "--epochs", "4", "--steps", "25", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    run = tmp_path / "predator_prey_alternating__seed0"
    assert (run / "q_table_predator_0.json").exists() and (run / "q_table_prey_0.json").exists()
    assert "predator_cumulative_reward" in result.output and "prey_cumulative_reward" in result.output
    import pandas as pd

    metrics = pd.read_csv(run / "metrics.csv")
    learning = metrics[metrics.learning].groupby("epoch").role.first().tolist()
    assert learning == ["predator", "predator", "prey", "prey"]
