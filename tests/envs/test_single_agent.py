"""The Gymnasium environments: the API checker, seeding, episode ends, info."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import marl_robobo  # noqa: F401  (registers the environments)
from marl_robobo.envs import ForagingEnv, ObstacleAvoidanceEnv

IDS = ["marl_robobo/ObstacleAvoidance-v0", "marl_robobo/Foraging-v0"]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("observation", ["discrete", "features"])
def test_gymnasium_env_checker_passes(env_id, observation):
    env = gym.make(env_id, observation=observation, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", IDS)
def test_spaces(env_id):
    env = gym.make(env_id)
    assert env.action_space == gym.spaces.Discrete(6)
    assert env.observation_space == gym.spaces.Discrete(7 if "Obstacle" in env_id else 12)


def episode(env, seed, steps=150):
    obs, info = env.reset(seed=seed)
    trace = [obs]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(6)))
        trace.append((obs, reward, info["crash"], info["new_cells"]))
        if terminated or truncated:
            break
    return trace, env.unwrapped.world.poses.copy()


@pytest.mark.parametrize("cls", [ObstacleAvoidanceEnv, ForagingEnv])
def test_same_seed_same_episode(cls):
    a, pa = episode(cls(), 7)
    b, pb = episode(cls(), 7)
    assert a == b and np.array_equal(pa, pb)
    c, pc = episode(cls(), 8)
    assert not np.array_equal(pa, pc)


def test_truncates_at_the_step_budget():
    env = ObstacleAvoidanceEnv(max_steps=5)
    env.reset(seed=0)
    ends = [env.step(0)[3] for _ in range(5)]
    assert ends == [False] * 4 + [True]


def test_foraging_terminates_when_all_food_is_eaten(make_scenario):
    sc = make_scenario("[food]\ncount = 1\n[camera]\ntilt_deg = 10\n", robots='[[robots]]\nname = "r"\nstart = { x = 0.3, y = 1.0 }')
    env = ForagingEnv(scenario=sc, max_steps=300)
    for seed in range(200):
        env.reset(seed=seed)
        fx, fy = env.world.food_positions[0]
        if fx > 0.7 and abs(fy - 1.0) < 0.02:
            break
    terminated = False
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(0)  # forwards
        if terminated:
            break
    assert terminated and info["food_eaten"] == 1 and info["food_left"] == 0


def test_reward_is_the_sum_of_named_terms():
    env = ObstacleAvoidanceEnv(progress_reward=2.0, collision_reward=-5.0)
    env.reset(seed=1)
    for _ in range(40):
        _, reward, _, _, info = env.step(0)
        terms = env.describe()["reward_terms"]
        assert set(terms) == {"state", "progress", "collision"}
        assert {k: info[f"reward_{k}"] for k in terms} == terms
        assert reward == pytest.approx(sum(terms.values()))


def test_progress_pays_for_driving_forwards_in_free_space():
    env = ObstacleAvoidanceEnv(progress_reward=1.0)
    env.reset(seed=3)
    _, _, _, _, info = env.step(0)
    forwards = info["reward_progress"]
    _, _, _, _, info = env.step(5)  # backwards
    assert forwards > 0.4 and info["reward_progress"] == 0.0


def test_bad_arguments_are_clear_errors():
    with pytest.raises(ValueError, match="observation"):
        ObstacleAvoidanceEnv(observation="pixels")
    with pytest.raises(ValueError, match="needs food"):
        ForagingEnv(scenario="oa_walls")
    for bad in (0, 2.5, True, "15"):
        with pytest.raises(ValueError, match="last_seen_steps must be a whole number of steps >= 1"):
            ForagingEnv(last_seen_steps=bad)
        with pytest.raises(ValueError, match="search_steps must be a whole number of steps >= 1"):
            ForagingEnv(search_steps=bad)
    with pytest.raises(ValueError, match=r"search_steps \(15\) must be longer than last_seen_steps \(15\)"):
        ForagingEnv(last_seen_steps=15, search_steps=15)
    env = ObstacleAvoidanceEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(9)


def test_search_steps_adds_a_searching_state():
    """``search_steps`` makes the observation space 13 states, and a robot that circles where
    it sees no food reaches the 13th; the option is in the table's controller record."""
    env = ForagingEnv("gen_foraging", last_seen_steps=2, search_steps=4)
    check_env(env)
    assert env.observation_space == gym.spaces.Discrete(13) and env.task.states[12] == "nothing_searching"
    env.reset(seed=0)
    states = [env.step(4)[0] for _ in range(300)]  # back_right: circles on the spot
    assert 12 in states and 11 in states
    assert env.controller_record()["target"]["search_steps"] == 4
    assert ForagingEnv().controller_record()["target"]["search_steps"] is None


def test_render_gives_the_top_down_view_and_camera():
    env = ForagingEnv(render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape[0] >= 200 and frame.shape[1] > frame.shape[0]


def test_braitenberg_baseline_avoids_walls_without_bad_decisions():
    from marl_robobo.experiments.evaluation import evaluate
    from marl_robobo.experiments.policies import BraitenbergPolicy, RandomPolicy

    brait = evaluate(BraitenbergPolicy(), "obstacle_avoidance", "oa_walls", episodes=2, steps=300)
    rand = evaluate(RandomPolicy(), "obstacle_avoidance", "oa_walls", episodes=2, steps=300)
    assert brait.bad_decisions.sum() == 0
    assert brait.crashes.sum() < rand.crashes.sum()
    assert brait.coverage.mean() > rand.coverage.mean()


def test_reverse_speed_sets_the_backwards_action_only():
    env = ObstacleAvoidanceEnv(reverse_speed=30)
    table = {a.name: (a.left, a.right) for a in env.task.actions}
    assert table["backwards"] == (-30, -30) and table["back_left"] == (-20, -60) and table["forwards"] == (60, 60)
    with pytest.raises(ValueError, match="reverse speed"):
        ObstacleAvoidanceEnv(reverse_speed=0)


def test_ir_priority_reaches_the_state_mapping():
    assert ObstacleAvoidanceEnv(ir_priority="stronger").task.ir.priority == "stronger"
    assert ObstacleAvoidanceEnv().task.ir.priority == "front"
    with pytest.raises(ValueError, match="priority"):
        ObstacleAvoidanceEnv(ir_priority="nearest")


def test_mask_reverse_behind_masks_reversing_where_an_obstacle_is_behind():
    check_env(ObstacleAvoidanceEnv(mask_reverse_behind=True, ir_priority="stronger"), skip_render_check=True)
    env = ObstacleAvoidanceEnv("oa_walls", mask_reverse_behind=True, ir_priority="stronger")
    _, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [1] * 6  # nothing sensed: every action
    backwards = [a.name for a in env.task.actions].index("backwards")
    for _ in range(200):  # reverse until a wall is behind
        _, _, _, _, info = env.step(backwards)
        if env.task.states[info["state"]].startswith("object_back"):
            break
    assert env.task.states[info["state"]].startswith("object_back")
    assert info["action_mask"].tolist() == [1, 1, 1, 0, 0, 0]  # forwards and the forward arcs only
    assert "action_mask" not in ObstacleAvoidanceEnv().reset(seed=0)[1] and ObstacleAvoidanceEnv().task.action_mask is None
    with pytest.raises(ValueError, match="mask_reverse_behind must be true or false"):
        ObstacleAvoidanceEnv(mask_reverse_behind="yes")


def test_split_back_adds_a_state_the_robot_meets_reversing_into_a_wall():
    check_env(ObstacleAvoidanceEnv(split_back=True), skip_render_check=True)
    env = ObstacleAvoidanceEnv("oa_walls", split_back=True)
    assert env.observation_space.n == 8 and env.task.states[-1] == "object_back_both_right_nearer"
    backwards = [a.name for a in env.task.actions].index("backwards")
    seen = set()
    for episode in range(4):  # reverse from random poses until both back sensors see a wall
        env.reset(seed=episode)
        for _ in range(200):
            state = env.step(backwards)[0]
            if env.task.states[state].startswith("object_back_both"):
                seen.add(env.task.states[state])
                break
    assert seen  # reversing into a wall, the robot meets a split state
    with pytest.raises(ValueError, match="split_back must be true or false"):
        ObstacleAvoidanceEnv(split_back="yes")


def _first_infos_behind(env, action: str, starts: int = 20) -> list[dict]:
    """The info of the first step with an obstacle behind, from each of ``starts`` random poses
    whose robot meets one within 100 steps of ``action`` (an arc may circle in the open)."""
    infos, index = [], [a.name for a in env.task.actions].index(action)
    for seed in range(starts):
        env.reset(seed=seed)
        for _ in range(100):
            info = env.step(index)[4]
            if env.task.states[info["state"]].startswith("object_back"):
                infos.append(info)
                break
    return infos


def test_turn_memory_reads_the_turn_of_the_action_just_taken():
    check_env(ObstacleAvoidanceEnv(turn_memory=True), skip_render_check=True)
    env = ObstacleAvoidanceEnv("oa_walls", turn_memory=True)
    for action, suffix in (("back_left", "_turning_right"), ("back_right", "_turning_left"), ("backwards", "")):
        met = [env.task.states[info["state"]] for info in _first_infos_behind(env, action)]
        assert met and all(name.endswith(suffix) and name.count("turning") == bool(suffix) for name in met)
    with pytest.raises(ValueError, match="turn_memory must be true or false"):
        ObstacleAvoidanceEnv(turn_memory=1)


def test_keep_turning_leaves_a_turning_robot_only_the_actions_that_turn_it_the_same_way():
    check_env(ObstacleAvoidanceEnv(turn_memory=True, keep_turning=True), skip_render_check=True)
    env = ObstacleAvoidanceEnv("oa_walls", turn_memory=True, keep_turning=True)
    names = [a.name for a in env.task.actions]
    for action, allowed in (("back_right", {"up_left", "back_right"}), ("back_left", {"up_right", "back_left"}), ("backwards", set(names))):
        masks = [info["action_mask"].tolist() for info in _first_infos_behind(env, action)]
        assert masks and all(mask == [int(name in allowed) for name in names] for mask in masks)
    assert env.reset(seed=0)[1]["action_mask"].tolist() == [1] * 6  # nothing sensed: every action
    both = ObstacleAvoidanceEnv(turn_memory=True, keep_turning=True, mask_reverse_behind=True).task
    turning = [s for s, name in enumerate(both.states) if "turning" in name]
    assert all(both.action_mask[s].sum() == 1 and both.actions[both.action_mask[s].argmax()].name.startswith("up_") for s in turning)
    with pytest.raises(ValueError, match="needs turn_memory"):
        ObstacleAvoidanceEnv(keep_turning=True)
    with pytest.raises(ValueError, match="keep_turning must be true or false"):
        ObstacleAvoidanceEnv(turn_memory=True, keep_turning="yes")


def test_mask_bad_decisions_masks_turning_towards_a_sensed_obstacle_and_nothing_else():
    env = ObstacleAvoidanceEnv("oa_walls", mask_bad_decisions=True)
    check_env(env, skip_render_check=True)
    task, names = env.task, [a.name for a in env.task.actions]
    masked = {(task.states[s], names[a]) for s, a in zip(*np.nonzero(~task.action_mask))}
    assert masked == {(state, action) for state in task.states for action in names if task.bad_decision(task.states.index(state), task.actions[names.index(action)])}
    assert ("object_right", "back_left") in masked and ("object_left", "up_left") in masked and not any(s == "object_front" for s, _ in masked)
    bad = {}
    for mask in (False, True):  # a random walk makes bad decisions, and none when it keeps to the mask
        walk, rng = ObstacleAvoidanceEnv("oa_obstacles", mask_bad_decisions=mask, max_steps=300), np.random.default_rng(0)
        _, info = walk.reset(seed=0)
        bad[mask] = 0
        for _ in range(300):
            _, _, _, _, info = walk.step(rng.choice(np.flatnonzero(info["action_mask"])) if mask else rng.integers(6))
            bad[mask] += info["bad_decision"]
    assert bad[False] > 0 and bad[True] == 0
    with pytest.raises(ValueError, match="mask_bad_decisions must be true or false"):
        ObstacleAvoidanceEnv(mask_bad_decisions=1)


def test_a_tables_policy_keeps_to_the_mask_greedy_and_dithering():
    from marl_robobo.experiments.policies import TablePolicy
    from marl_robobo.learning import QTable

    env = ObstacleAvoidanceEnv(mask_reverse_behind=True)
    actions = [a.name for a in env.task.actions]
    values = np.zeros((len(env.task.states), len(actions)))
    values[:, actions.index("backwards")] = 1.0  # reversing is every state's best
    values[:, actions.index("up_left")] = 0.5
    table = QTable(env.task.name, env.task.states, actions, values)
    behind, nothing = env.task.states.index("object_back_left"), env.task.states.index("nothing")
    rng = np.random.default_rng(0)
    greedy, dithering = TablePolicy(table), TablePolicy(table, epsilon=1.0)
    greedy.check(env)
    dithering.check(env)
    assert actions[greedy.act(behind, {}, rng)] == "up_left" and actions[greedy.act(nothing, {}, rng)] == "backwards"
    assert {actions[dithering.act(behind, {}, rng)] for _ in range(200)} == {"forwards", "up_left", "up_right"}
