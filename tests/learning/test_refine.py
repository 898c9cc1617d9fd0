"""Rollout refinement of a greedy policy, on the real simulator."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from marl_robobo.analysis import load_runs
from marl_robobo.envs.single_agent import ObstacleAvoidanceEnv
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.envs.predator_prey_v0 import parallel_env
from marl_robobo.experiments.refinement import ChaseScorer, PolicyScorer, mirror_label, mirror_pairs, polish, refine, symmetrize
from marl_robobo.experiments.runs import load_tables
from marl_robobo.experiments.training import train
from marl_robobo.learning import QTable
from marl_robobo.sim import ScenarioError
from marl_robobo.tasks.actions import CHASE_ACTIONS, MOVE_ACTIONS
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


def test_a_climb_under_an_action_mask_compares_and_keeps_only_allowed_actions():
    envs = [ObstacleAvoidanceEnv("oa_walls", max_steps=150, mask_reverse_behind=True, **EXPLORE_ENV)]
    masked = PolicyScorer(envs, [0, 1], 150, crash_cost=0.5)
    mask = envs[0].task.action_mask
    into_behind = REVERSING[:3] + ["backwards", "back_right", "back_left"] + REVERSING[-1:]  # reverses into what is behind
    refined, rows = refine([table_of(into_behind)], masked, rounds=1)
    behind = [s for s in OA_STATES if s.startswith("object_back")]
    assert all(refined.greedy_policy()[s] in ("forwards", "up_left", "up_right") for s in behind)
    assert set(rows[rows.state.isin(behind) & (rows.phase == "round")].action) == {"forwards", "up_left", "up_right"}
    assert len(rows[rows.phase == "round"]) == mask.sum()
    for row, allowed in zip(refined.values, mask):  # a masked action's value lies below every allowed one
        assert (row[~allowed] < row[allowed].min()).all()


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


TURN = ["up_left", "forwards", "up_right"]
SEEK = TURN + TURN + ["forwards", "up_right", "up_left", "up_left", "up_right", "up_left"]  # drives into food
HOVER = SEEK[:6] + ["back_left", "back_left", "back_right"] + SEEK[9:]  # backs off what the IRs see close


@pytest.mark.parametrize("measure", ["food_per_step", "steps_to_all_food"])
def test_foraging_policies_score_by_how_fast_they_eat(measure):
    from marl_robobo.envs.single_agent import ForagingEnv

    score = PolicyScorer([ForagingEnv(max_steps=200, food_reward=100.0)], [0, 1], 200, crash_cost=0.5, foraging_measure=measure)
    assert score(indices(SEEK)) > score(indices(HOVER)) > 1 > score(indices(["backwards"] * 12))


def rollout(env, seed: int, policy: list[int] | None, steps: int) -> tuple[int, int, int]:
    """Food eaten, steps and crashes of one episode, a random walk when ``policy`` is None."""
    state, _ = env.reset(seed=seed)
    rng, eaten, crashes = np.random.default_rng(seed), 0, 0
    for t in range(1, steps + 1):
        state, _, terminated, truncated, info = env.step(policy[state] if policy else int(rng.integers(6)))
        eaten, crashes = eaten + info["food_eaten"], crashes + bool(info["crash"])
        if terminated or truncated:
            return eaten, t, crashes
    return eaten, steps, crashes


def test_a_dithering_policy_is_scored_with_its_random_actions():
    from marl_robobo.envs.single_agent import ForagingEnv

    env = ForagingEnv(max_steps=200, food_reward=100.0)
    greedy = PolicyScorer([env], [0, 1], 200, crash_cost=0.5)
    dithering = PolicyScorer([env], [0, 1], 200, crash_cost=0.5, epsilon=0.3)
    again = PolicyScorer([env], [0, 1], 200, crash_cost=0.5, epsilon=0.3)
    assert dithering.random_unit == greedy.random_unit  # a random walk is a random walk
    assert dithering(indices(SEEK)) == again(indices(SEEK)) != greedy(indices(SEEK))  # seeded draws, other actions
    # with every action random, the table no longer matters
    everything = PolicyScorer([env], [0, 1], 200, crash_cost=0.5, epsilon=1.0)
    assert everything(indices(SEEK)) == everything(indices(["backwards"] * 12))


@pytest.mark.parametrize("measure, mean", [("steps_to_all_food", np.mean), ("log_steps_to_all_food", lambda t: np.exp(np.mean(np.log(t))))])
def test_steps_to_all_food_is_a_random_walks_mean_time_over_the_policys(measure, mean):
    from marl_robobo.envs.single_agent import ForagingEnv

    env, starts, steps = ForagingEnv(max_steps=300, food_reward=100.0), [0, 1, 2], 300
    score = PolicyScorer([env], starts, steps, crash_cost=0.25, foraging_measure=measure)

    def mean_time(policy):
        runs = [rollout(env, s, policy, steps) for s in starts]
        # an unfinished episode at its own rate, one item counted when it ate none
        times = [t if eaten == 7 else t * 7 / max(eaten, 1) for eaten, t, _ in runs]
        return mean(times), np.mean([c for *_, c in runs])

    walk, _ = mean_time(None)
    for policy in (indices(SEEK), indices(HOVER)):
        time, crashes = mean_time(policy)
        assert score(policy) == pytest.approx(walk / time - 0.25 * crashes)
    finished = [rollout(env, s, indices(SEEK), steps) for s in starts]
    # both kinds counted (and unequal times, where the geometric and the arithmetic mean differ)
    assert any(eaten == 7 for eaten, *_ in finished) and any(eaten < 7 for eaten, *_ in finished)


def test_polish_climbs_the_kept_policy_on_rollouts_of_its_own():
    refined, _ = refine([table_of(REVERSING)], scorer(), rounds=0)
    own = PolicyScorer(scorer().envs, [5, 6, 7], 200, crash_cost=0.5)
    polished, rows = polish(refined, own, rounds=1)
    assert polished.greedy_policy()["nothing"] == "forwards"
    info = polished.metadata["refined"]["polish"]
    assert info["score_before"] == own(indices(REVERSING)) < info["score"] == own(polished.values.argmax(axis=1))
    assert set(rows.phase) == {"polish"} and len(rows) == len(OA_STATES) * len(ACTIONS)
    assert polished.metadata["refined"]["from_restart"] == refined.metadata["refined"]["from_restart"]


def test_mirror_images_swap_left_and_right_and_name_a_side_without_its_twin():
    assert [OA_STATES[j] for j in mirror_pairs(OA_STATES)] == [
        "object_front", "object_right", "object_left", "object_back_right", "object_back_left", "object_back_left_and_right", "nothing"]  # fmt: skip
    assert [ACTIONS[j] for j in mirror_pairs(tuple(ACTIONS))] == ["forwards", "up_right", "up_left", "back_right", "back_left", "backwards"]
    assert [mirror_label(a.name) for a in CHASE_ACTIONS][-2:] == ["turn_ccw_or_forwards", "turn_cw_or_forwards"]
    with pytest.raises(ValueError, match="no mirror image for \\['object_left'\\]"):
        mirror_pairs(("object_front", "object_left"))


def symmetric(policy: list[str]) -> bool:
    """Whether each state paired with its mirror image takes the mirror image of its action."""
    return all(mirror_label(policy[s]) == policy[m] for s, m in enumerate(mirror_pairs(OA_STATES)) if s != m)


@pytest.mark.parametrize("start", [REVERSING, ["back_left", "up_right", "forwards", "forwards", "back_left", "forwards", "backwards"]])
def test_a_mirrored_climb_moves_a_state_with_its_mirror_image(start):
    score = scorer()
    refined, rows = refine([table_of(start)], score, rounds=1, mirror=True)
    climbed = [refined.greedy_policy()[s] for s in OA_STATES]
    assert climbed != start and refined.metadata["refined"]["score"] > score(indices(start))
    # every pair moved together, to mirrored actions, or kept what it had
    pairs = [(s, m) for s, m in enumerate(mirror_pairs(OA_STATES)) if s != m]
    assert len(pairs) == 4
    for s, m in pairs:
        assert (climbed[s], climbed[m]) == (start[s], start[m]) or mirror_label(climbed[s]) == climbed[m]
    assert symmetric(start) <= symmetric(climbed)
    # a pair's six candidates are scored once for both states: 2 pairs and 3 lone states, six each
    assert len(score.scores) <= 1 + 5 * len(ACTIONS)
    # each row holds the scores of the policies compared, its greedy action the best (or tied)
    round_rows = rows[rows.phase == "round"]
    for state in OA_STATES:
        by_action = round_rows[round_rows.state == state].set_index("action").score
        assert len(by_action) == len(ACTIONS) and by_action[refined.greedy_policy()[state]] == by_action.max()
    for row in refined.values:
        assert np.count_nonzero(row == row.max()) == 1


# object_left drives on (forwards) where object_right turns away (up_left, whose mirror image is
# up_right): the one pair whose actions are not mirror images
LOPSIDED = ["back_left", "forwards", "up_left", "forwards", "forwards", "forwards", "forwards"]


def test_the_symmetry_check_scores_a_lopsided_pair_and_its_two_mirrored_versions():
    score = scorer(starts=3)
    checked, rows = symmetrize(table_of(LOPSIDED), score)
    versions = {"forwards/up_left": LOPSIDED,  # as it is, then each side's action mirrored onto the other
                "forwards/forwards": LOPSIDED[:2] + ["forwards"] + LOPSIDED[3:],
                "up_right/up_left": LOPSIDED[:1] + ["up_right"] + LOPSIDED[2:]}  # fmt: skip
    assert list(rows.phase) == ["symmetrize"] * 3 and set(rows.state) == {"object_left/object_right"}
    assert list(rows.action) == list(versions)
    scores = {v: score(indices(policy)) for v, policy in versions.items()}
    assert dict(zip(rows.action, rows.score)) == scores
    best = max(scores, key=scores.get)
    assert len(set(scores.values())) == 3 and best != "forwards/up_left"  # the check has a change to make here
    assert [checked.greedy_policy()[s] for s in OA_STATES] == versions[best]
    info = checked.metadata["refined"]["symmetrize"]
    assert info["score_before"] == scores["forwards/up_left"] and info["score"] == scores[best]
    assert len(info["changed"]) == 1 and symmetric([checked.greedy_policy()[s] for s in OA_STATES])
    for row in checked.values:
        assert np.count_nonzero(row == row.max()) == 1


def test_the_symmetry_check_leaves_a_symmetric_table_as_it_is():
    table = table_of(AVOIDING)
    checked, rows = symmetrize(table, scorer())
    assert rows.empty and np.array_equal(checked.values, table.values)
    assert checked.metadata["refined"]["symmetrize"]["changed"] == {}


def test_a_protocol_checks_its_polished_table_for_symmetry_on_starts_of_their_own(tmp_path):
    protocol = tiny_refined()
    polish_spec = dataclasses.replace(protocol.refine.polish, rounds=1, starts=1, symmetrize=2)
    protocol = dataclasses.replace(protocol, refine=dataclasses.replace(protocol.refine, polish=polish_spec))
    train(protocol, seed=4, out_dir=tmp_path / "run", progress=False)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["protocol"]["refine"]["polish"]["symmetrize"] == 2
    table = QTable.load(tmp_path / "run" / "q_table.json")
    info = table.metadata["refined"]["symmetrize"]
    rows = pd.read_csv(tmp_path / "run" / "refine.csv")
    checked = rows[rows.phase == "symmetrize"]
    assert len(checked) and (checked.groupby("state").size() == 3).all()  # this seed's polish leaves lopsided pairs
    assert set(checked.state) <= {"object_left/object_right", "object_back_left/object_back_right"}
    greedy = table.greedy_policy()
    for pair, versions in checked.groupby("state", sort=False):  # each pair kept its best version, the first of equals
        assert "/".join(greedy[s] for s in pair.split("/")) == versions.action.iloc[int(np.argmax(versions.score.to_numpy()))]
    assert info["score"] >= info["score_before"] and len(info["changed"]) <= checked.state.nunique()


def test_a_polished_run_keeps_its_polish_in_the_table_and_refine_csv(tmp_path):
    protocol = tiny_refined()
    protocol = dataclasses.replace(protocol, refine=dataclasses.replace(
        protocol.refine, polish=dataclasses.replace(protocol.refine.polish, rounds=1, starts=1)))  # fmt: skip
    train(protocol, seed=4, out_dir=tmp_path / "run", progress=False)
    table = QTable.load(tmp_path / "run" / "q_table.json")
    info = table.metadata["refined"]["polish"]
    assert info["score"] >= info["score_before"]
    rows = pd.read_csv(tmp_path / "run" / "refine.csv")
    assert (rows.phase == "polish").sum() == len(OA_STATES) * len(ACTIONS)
    # the polished table's rows are the polish's scores: its greedy action is the best of each state's six
    last = rows[rows.phase == "polish"]
    for s, state in enumerate(table.states):
        scores = last[last.state == state].set_index("action").score
        assert scores[table.greedy_policy()[state]] == scores.max()


def test_a_protocol_climbs_mirrored_in_its_refinement_and_its_polish(tmp_path):
    protocol = tiny_refined()
    polish_spec = dataclasses.replace(protocol.refine.polish, rounds=1, starts=1, mirror=True)
    protocol = dataclasses.replace(protocol, refine=dataclasses.replace(protocol.refine, mirror=True, polish=polish_spec))
    train(protocol, seed=4, out_dir=tmp_path / "run", progress=False)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["protocol"]["refine"]["mirror"] and config["protocol"]["refine"]["polish"]["mirror"]
    rows = pd.read_csv(tmp_path / "run" / "refine.csv")
    assert set(rows[rows.phase == "round"].state) == set(OA_STATES)
    # in the polish, a state's score for an action is its mirror image's for the mirrored action (one
    # policy scored for both), but where the policy kept its own actions, not a mirrored pair
    kept = QTable.load(tmp_path / "run" / "q_table.json").greedy_policy()
    score = {(r.state, r.action): r.score for r in rows[rows.phase == "polish"].itertuples()}
    assert len(score) == len(OA_STATES) * len(ACTIONS)
    compared = 0
    for state, other in zip(OA_STATES, (OA_STATES[j] for j in mirror_pairs(OA_STATES))):
        for a in ACTIONS:
            if state != other and a != kept[state] and mirror_label(a) != kept[other]:
                assert score[state, a] == score[other, mirror_label(a)]
                compared += 1
    assert compared >= 4 * 4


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


CHASE = ["up_left", "forwards", "up_right"] * 2 + ["backwards", "up_right", "up_left", "up_left", "up_right", "turn_ccw_or_forwards"]
FLEEING = ["backwards"] * 12  # backs away from everything


def chase_rollout(env, seed: int, policy: list[int] | None, steps: int) -> tuple[int, int]:
    """Steps until the prey is caught (``steps`` when it is not) and the contacts with walls or
    obstacles begun, of one episode; a random walk when ``policy`` is None."""
    observations, _ = env.reset(seed=seed)
    rng, crashes, touching = np.random.default_rng(seed), 0, False
    for t in range(1, steps + 1):
        state = int(observations["predator_0"])
        observations, _, _, _, infos = env.step({"predator_0": policy[state] if policy else int(rng.integers(6))})
        crashes, touching = crashes + (infos["predator_0"]["touching"] and not touching), infos["predator_0"]["touching"]
        if not env.agents:
            return (t if env.captured else steps), crashes
    return steps, crashes


def test_a_chase_scores_how_soon_the_predator_catches_its_prey():
    env, starts, steps = parallel_env(scenario="predator_prey", max_cycles=300), [0, 1, 2], 300
    score = ChaseScorer([env], starts, steps, crash_cost=0.1)
    names = [a.name for a in CHASE_ACTIONS]
    chasing, fleeing = [names.index(a) for a in CHASE], [names.index(a) for a in FLEEING]
    walk = np.mean([chase_rollout(env, s, None, steps)[0] for s in starts])
    for policy in (chasing, fleeing):
        runs = np.array([chase_rollout(env, s, policy, steps) for s in starts])
        assert score(policy) == pytest.approx(walk / runs[:, 0].mean() - 0.1 * runs[:, 1].mean())
    assert score(chasing) > 1 > score(fleeing)
    caught = [chase_rollout(env, s, chasing, steps)[0] for s in starts]
    assert max(caught) < steps  # the chasing policy catches the wanderer from every start


def test_a_chase_is_refined_only_with_one_learning_predator(tmp_path):
    with pytest.raises(ValueError, match="one learning agent"):
        ChaseScorer([parallel_env(scenario="predator_prey_learning")], [0], 10, crash_cost=0.0)
    path = tmp_path / "chase.toml"
    path.write_text('name = "x"\ntask = "predator_prey"\n[[stages]]\nscenario = "predator_prey_learning"\nepochs = 1\nsteps = 5\n'
                    "[refine]\nrestarts = 2\n")  # fmt: skip
    with pytest.raises(ScenarioError, match="refine.*prey_0"):
        load_protocol(path)


def tiny_refined_chase():
    protocol = load_protocol("predator_prey_general").scaled(epochs=1, steps=40)
    refine = dataclasses.replace(protocol.refine, restarts=2, rounds=1, starts=1, steps=60, scenarios=("predator_prey",))
    return dataclasses.replace(protocol, stages=protocol.stages[:1], refine=refine)


def test_a_refined_chase_keeps_the_predators_table_and_resumes_as_an_uninterrupted_run(tmp_path):
    whole = train(tiny_refined_chase(), seed=3, out_dir=tmp_path / "whole", progress=False)
    assert sorted(whole.restart.unique()) == [0, 1]
    cut = train(tiny_refined_chase(), seed=3, out_dir=tmp_path / "cut", progress=False, stop_after=1)  # after restart 0
    assert len(cut) == 1 and not (tmp_path / "cut" / "q_table_predator_0.json").exists()
    resumed = train(tiny_refined_chase(), seed=3, out_dir=tmp_path / "cut", progress=False)
    pd.testing.assert_frame_equal(whole, resumed)
    a, b = (load_tables(tmp_path / d)["predator_0"] for d in ("whole", "cut"))
    assert np.array_equal(a.values, b.values) and a.metadata["refined"] == b.metadata["refined"]
    info = a.metadata["refined"]
    assert info["score"] == max(info["refined_scores"].values()) >= max(info["restart_scores"])
    assert a.metadata["env"]["last_seen_steps"] == 15 and a.states[0] == "prey_far_left"  # the chase's table, its options
    rows = pd.read_csv(tmp_path / "whole" / "refine.csv")
    assert (rows.phase == "round").sum() == len(a.states) * len(a.actions)


@pytest.mark.parametrize("refine, key", [
    ('scenarios = ["no_such_map"]', "refine.scenarios[0]"),
    ('foraging_measure = "steps_to_all_food"', "refine.foraging_measure"),  # an obstacle avoidance protocol
    ('foraging_measure = "fastest"', "refine.foraging_measure"),
    ('polish = { rounds = 1, foraging_measure = "log_steps_to_all_food" }', "refine.polish.foraging_measure"),
    ('polish = { rounds = 1, scenarios = ["no_such_map"] }', "refine.polish.scenarios[0]"),
    ('polish = { rounds = 1, foraging_measure = "steps_to_all_food" }', "refine.polish.foraging_measure"),
    ('polish = { rounds = -1 }', "refine.polish.rounds"),
    ('polish = { rounds = 1, epsilon = 1.5 }', "refine.polish.epsilon"),
    ('mirror = "yes"', "refine.mirror"),
    ('polish = { rounds = 1, confirm = -4 }', "refine.polish.confirm"),
    ('polish = { rounds = 2, fresh_starts = 1 }', "refine.polish.fresh_starts"),
    ('polish = { rounds = 1, symmetrize = -8 }', "refine.polish.symmetrize"),
])  # fmt: skip
def test_bad_refine_options_name_the_key(tmp_path, refine, key):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\ntask = "obstacle_avoidance"\n[[stages]]\nscenario = "oa_walls"\nepochs = 1\nsteps = 5\n'
                    f"[refine]\nrestarts = 2\n{refine}\n")  # fmt: skip
    with pytest.raises(ScenarioError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_protocol(path)


def test_a_protocols_evaluation_runs_its_tables_dithering_too(tmp_path):
    from marl_robobo.experiments.evaluation import evaluate_runs

    protocol = load_protocol("obstacle_avoidance").scaled(epochs=1, steps=20)
    protocol = dataclasses.replace(protocol, evaluation=dataclasses.replace(protocol.evaluation, scenarios=("oa_walls",), episodes=1,
                                                                            epsilon=0.2))  # fmt: skip
    train(protocol, seed=0, out_dir=tmp_path, progress=False)
    rows = evaluate_runs(protocol, [(0, tmp_path)], steps=50, progress=False)
    assert sorted(rows.policy.unique()) == ["braitenberg", "learned", "learned_eps0.2", "random"]
    path = tmp_path / "chase.toml"
    path.write_text('name = "x"\ntask = "predator_prey"\n[[stages]]\nscenario = "predator_prey"\nepochs = 1\nsteps = 5\n'
                    "[evaluation]\nepsilon = 0.1\n")  # fmt: skip
    with pytest.raises(ScenarioError, match="evaluation.epsilon"):
        load_protocol(path)


def test_the_mask_shapes_the_refined_table_and_leaves_q_learning_as_it_is(tmp_path):
    protocol = load_protocol("obstacle_avoidance_dr").scaled(epochs=1, steps=30)
    assert protocol.env["mask_reverse_behind"]
    protocol = dataclasses.replace(protocol, refine=dataclasses.replace(protocol.refine, restarts=2, rounds=1, starts=1))
    unmasked = dataclasses.replace(protocol, env={k: v for k, v in protocol.env.items() if k != "mask_reverse_behind"})
    train(protocol, seed=3, out_dir=tmp_path / "masked", progress=False)
    train(unmasked, seed=3, out_dir=tmp_path / "plain", progress=False)
    for k in (0, 1):  # the Q-learning restarts learn every action's value, as without the mask
        a, b = (QTable.load(tmp_path / run / f"restart{k}" / "q_table.json") for run in ("masked", "plain"))
        assert np.array_equal(a.values, b.values)
    mask = ObstacleAvoidanceEnv(**protocol.env).task.action_mask
    refined = QTable.load(tmp_path / "masked" / "q_table.json")
    assert all((row[~allowed] < row[allowed].min()).all() for row, allowed in zip(refined.values, mask))
    assert refined.metadata["env"]["mask_reverse_behind"]


def test_a_confirmed_polish_adopts_only_the_changes_that_also_win_on_other_starts():
    refined, _ = refine([table_of(REVERSING)], scorer(), rounds=0)
    own = PolicyScorer(scorer().envs, [5, 6, 7], 200, crash_cost=0.5)
    other = PolicyScorer(scorer().envs, [30, 31], 200, crash_cost=0.5)
    polished, rows = polish(refined, own, rounds=2, confirm=other)
    # every change passes a confirmation: replaying them gives the polished policy
    policy, outcomes = indices(REVERSING), []
    confirmations = rows[rows.phase == "polish_confirm"]
    for current, candidate in zip(confirmations.iloc[::2].itertuples(), confirmations.iloc[1::2].itertuples()):
        s = OA_STATES.index(current.state)
        assert candidate.state == current.state and current.action == ACTIONS[policy[s]]
        assert current.score == other(policy)
        outcomes.append(candidate.score > current.score)
        if outcomes[-1]:
            policy[s] = ACTIONS.index(candidate.action)
    assert any(outcomes) and not all(outcomes)  # changes adopted and changes turned down
    assert list(polished.values.argmax(axis=1)) == policy
    for row in polished.values:
        assert np.count_nonzero(row == row.max()) == 1
    # a turned-down candidate keeps its score in its state's row, a float step below the kept action's
    last = rows[(rows.phase == "polish") & (rows["round"] == rows["round"].max())]
    below = [state for state in OA_STATES if last[last.state == state].score.max() > polished.values[OA_STATES.index(state)].max()]
    assert not below
    outscored = [s for s, state in enumerate(OA_STATES) if last[last.state == state].score.max() > own(policy)]
    assert outscored and all(polished.values[s].max() == np.nextafter(last[last.state == OA_STATES[s]].score.max(), np.inf) for s in outscored)


def test_confirming_on_the_climbs_own_starts_climbs_as_without():
    refined, _ = refine([table_of(REVERSING)], scorer(), rounds=0)
    own = PolicyScorer(scorer().envs, [5, 6, 7], 200, crash_cost=0.5)
    plain, plain_rows = polish(refined, own, rounds=2)
    same, rows = polish(refined, own, rounds=2, confirm=own)
    assert np.array_equal(plain.values, same.values) and (rows.phase == "polish_confirm").sum() >= 2
    pd.testing.assert_frame_equal(plain_rows, rows[rows.phase == "polish"].reset_index(drop=True))


def test_a_refinement_resumed_from_its_state_file_keeps_its_confirmations(tmp_path):
    tables = [table_of(REVERSING), table_of(["forwards"] * len(OA_STATES))]
    other = PolicyScorer(scorer().envs, [30], 150, crash_cost=0.5)
    whole, rows = refine(tables, scorer(), rounds=1, target=np.inf, state_file=tmp_path / "state.json", confirm=other)
    assert (rows.phase == "round_confirm").sum() >= 2 and set(rows[rows.phase == "round"].restart) == {0, 1}
    fresh, fresh_other = scorer(), PolicyScorer(scorer().envs, [30], 150, crash_cost=0.5)
    again, resumed = refine(tables, fresh, rounds=1, target=np.inf, state_file=tmp_path / "state.json", confirm=fresh_other)
    assert len(fresh.scores) == 2 and not fresh_other.scores  # the climbs read back, not climbed again
    assert np.array_equal(whole.values, again.values)
    pd.testing.assert_frame_equal(rows, resumed)


def test_a_protocol_confirms_its_climbs_changes_on_starts_of_their_own(tmp_path):
    protocol = tiny_refined()
    polish_spec = dataclasses.replace(protocol.refine.polish, rounds=1, starts=1, confirm=1)
    protocol = dataclasses.replace(protocol, refine=dataclasses.replace(protocol.refine, confirm=1, polish=polish_spec))
    train(protocol, seed=4, out_dir=tmp_path / "run", progress=False)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["protocol"]["refine"]["confirm"] == config["protocol"]["refine"]["polish"]["confirm"] == 1
    rows = pd.read_csv(tmp_path / "run" / "refine.csv")
    assert {"round_confirm", "polish_confirm"} <= set(rows.phase)
    table = QTable.load(tmp_path / "run" / "q_table.json")
    for row in table.values:
        assert np.count_nonzero(row == row.max()) == 1


def test_a_polish_on_fresh_starts_scores_every_round_after_the_first_on_its_own():
    refined, _ = refine([table_of(REVERSING)], scorer(), rounds=0)
    own = PolicyScorer(scorer().envs, [5, 6, 7], 200, crash_cost=0.5)
    later = {1: PolicyScorer(scorer().envs, [8, 9, 10], 200, crash_cost=0.5)}
    once, once_rows = polish(refined, own, rounds=1)
    polished, rows = polish(refined, own, rounds=2, fresh=later.__getitem__)
    # the first round climbs on the polish's own starts, as it does without fresh ones
    pd.testing.assert_frame_equal(once_rows, rows[rows["round"] == 0])
    # replaying the second round on the fresh starts gives its rows and the polished policy
    policy = once.values.argmax(axis=1)
    assert later[1](policy) != own(policy)  # the fresh starts score differently
    second = rows[rows["round"] == 1]
    assert len(second) == len(OA_STATES) * len(ACTIONS)
    for s, state in enumerate(OA_STATES):
        scored = second[second.state == state]
        variants = {a: policy.copy() for a in range(len(ACTIONS))}
        for a, variant in variants.items():
            variant[s] = a
        assert [later[1](variants[ACTIONS.index(a)]) for a in scored.action] == list(scored.score)
        best = max(range(len(ACTIONS)), key=lambda a: later[1](variants[a]))
        if later[1](variants[best]) > later[1](policy):
            policy = variants[best]
    assert list(polished.values.argmax(axis=1)) == list(policy)


@pytest.mark.parametrize("climb", ["refine", "polish"])
def test_a_protocol_climbs_on_fresh_starts_after_the_first_round(tmp_path, climb):
    protocol = tiny_refined()
    runs = {}
    for fresh in (False, True):
        polish_spec = dataclasses.replace(protocol.refine.polish, rounds=2, starts=1, steps=150, fresh_starts=fresh and climb == "polish")
        refine_spec = dataclasses.replace(protocol.refine, rounds=2, polish=polish_spec, fresh_starts=fresh and climb == "refine")
        train(dataclasses.replace(protocol, refine=refine_spec), seed=4, out_dir=tmp_path / str(fresh), progress=False)
        runs[fresh] = pd.read_csv(tmp_path / str(fresh) / "refine.csv")
    config = json.loads((tmp_path / "True" / "config.json").read_text())["protocol"]["refine"]
    assert (config["fresh_starts"], config["polish"]["fresh_starts"]) == (climb == "refine", climb == "polish")
    phase = "round" if climb == "refine" else "polish"
    before = [rows.iloc[:rows.index[(rows.phase == phase) & (rows["round"] == 1)][0]] for rows in runs.values()]
    pd.testing.assert_frame_equal(*before)  # the same climbs up to the second round
    second = [rows[(rows.phase == phase) & (rows["round"] == 1)].reset_index(drop=True) for rows in runs.values()]
    assert len(second[0]) == len(second[1]) >= len(ACTIONS)
    assert not second[0].score.equals(second[1].score)  # scored on other starts
