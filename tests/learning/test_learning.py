"""Q-learning and SARSA updates on worked examples, schedules, tie-breaking, Q-table files."""

import json
import os

import numpy as np
import pytest

from marl_robobo.learning import (
    ConstantEpsilon,
    ExponentialEpsilon,
    LinearEpsilon,
    QLearningAgent,
    QTable,
    QTableMismatch,
    SarsaAgent,
    allowed_actions,
    epsilon_greedy_action,
    hold_masked_below,
)  # fmt: skip


def table(values=None):
    return QTable("toy", ["s0", "s1"], ["a0", "a1", "a2"], values)


def test_standard_update_on_a_worked_example():
    q = table(np.array([[0.5, 0.0, 0.0], [2.0, 1.0, 0.0]]))
    agent = QLearningAgent(q, alpha=0.1, gamma=0.9)
    error = agent.update(0, 0, reward=1.0, next_state=1, terminal=False)
    # target = 1 + 0.9 * max(2, 1, 0) = 2.8; Q = 0.5 + 0.1 * (2.8 - 0.5) = 0.73
    assert error == pytest.approx(2.3) and q.values[0, 0] == pytest.approx(0.73)


def test_paper_literal_update_subtracts_q_twice():
    q = table(np.array([[0.5, 0.0, 0.0], [2.0, 1.0, 0.0]]))
    QLearningAgent(q, alpha=0.1, gamma=0.9, update_rule="paper_literal").update(0, 0, 1.0, 1, False)
    # (1 - 0.1) * 0.5 + 0.1 * (2.8 - 0.5) = 0.68
    assert q.values[0, 0] == pytest.approx(0.68)


def test_terminal_step_does_not_bootstrap():
    q = table(np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]]))
    QLearningAgent(q, alpha=0.5, gamma=0.9).update(0, 1, 2.0, 1, terminal=True)
    assert q.values[0, 1] == pytest.approx(1.0)


def test_sarsa_bootstraps_from_the_action_taken():
    q = table(np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 0.0]]))
    SarsaAgent(q, alpha=0.1, gamma=0.9).update(0, 0, 1.0, 1, False, next_action=1)
    assert q.values[0, 0] == pytest.approx(0.1 * (1.0 + 0.9 * 1.0))


def test_sarsa_lambda_carries_errors_back_along_replacing_traces():
    q = table()
    agent = SarsaAgent(q, alpha=0.5, gamma=0.9, trace_decay=0.8)
    agent.begin_episode()
    agent.update(0, 0, 1.0, 1, False, next_action=1)  # error 1: Q(0,0) 0.5; its trace 1 -> 0.72
    agent.update(1, 1, 2.0, 0, False, next_action=2)  # error 2 reaches (0,0) at 0.72: + 0.72; Q(1,1) 1.0
    assert q.values[0, 0] == pytest.approx(1.22) and q.values[1, 1] == pytest.approx(1.0)
    # Back in state 0 with another action: (0,0)'s trace is replaced, (1,1)'s (0.72) is not.
    agent.update(0, 1, 1.0, 1, True, next_action=0)  # error 1 - 0
    assert q.values[0, 0] == pytest.approx(1.22) and q.values[0, 1] == pytest.approx(0.5)
    assert q.values[1, 1] == pytest.approx(1.0 + 0.5 * 0.72)
    # A new episode carries nothing over: only the pair updated moves.
    before = q.values.copy()
    agent.begin_episode()
    agent.update(1, 2, 1.0, 0, True, next_action=0)
    changed = np.argwhere(q.values != before).tolist()
    assert changed == [[1, 2]] and q.values[1, 2] == pytest.approx(0.5)
    assert q.hyperparameters["trace_decay"] == 0.8


def test_sarsa_without_traces_is_one_step_sarsa():
    steps = [(0, 0, 1.0, 1, False, 1), (1, 1, 2.0, 0, False, 2), (0, 2, -1.0, 1, True, 0)]
    plain, zero = table(), table()
    one, none = SarsaAgent(plain, alpha=0.3, gamma=0.9), SarsaAgent(zero, alpha=0.3, gamma=0.9, trace_decay=0.0)
    for step in steps:
        one.update(*step)
        none.update(*step)
    assert np.array_equal(plain.values, zero.values) and "trace_decay" not in zero.hyperparameters
    with pytest.raises(ValueError, match="trace_decay"):
        SarsaAgent(table(), trace_decay=1.5)
    with pytest.raises(ValueError, match="standard update rule"):
        SarsaAgent(table(), update_rule="paper_literal", trace_decay=0.5)


def test_ties_are_broken_at_random_with_the_given_generator():
    agent = QLearningAgent(table(), rng=np.random.default_rng(0))
    picks = [agent.act(0) for _ in range(300)]
    assert set(picks) == {0, 1, 2}
    again = QLearningAgent(table(), rng=np.random.default_rng(0))
    assert picks == [again.act(0) for _ in range(300)]


def test_greedy_and_epsilon():
    agent = QLearningAgent(table(np.array([[0.0, 3.0, 1.0], [0.0, 0.0, 0.0]])), rng=np.random.default_rng(1))
    assert all(agent.act(0, 0.0) == 1 for _ in range(50))
    explored = [agent.act(0, 1.0) for _ in range(300)]
    assert set(explored) == {0, 1, 2}


def test_bad_hyperparameters_are_refused():
    with pytest.raises(ValueError, match="alpha"):
        QLearningAgent(table(), alpha=0.0)
    with pytest.raises(ValueError, match="update_rule"):
        QLearningAgent(table(), update_rule="fancy")


def test_schedules():
    paper = LinearEpsilon(start=0.6, end=0.1, step=0.1)
    assert [paper(e) for e in range(7)] == [0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.1]
    assert ExponentialEpsilon(1.0, 0.05, 0.5)(2) == 0.25 and ExponentialEpsilon(1.0, 0.05, 0.5)(20) == 0.05
    assert ConstantEpsilon(0.3)(99) == 0.3


def test_qtable_round_trip(tmp_path):
    q = table(np.arange(6.0).reshape(2, 3))
    q.hyperparameters["alpha"] = 0.1
    path = q.save(tmp_path / "q.json")
    back = QTable.load(path)
    assert back.states == q.states and back.actions == q.actions and np.array_equal(back.values, q.values)
    assert back.hyperparameters == {"alpha": 0.1}
    # Readable without the library: plain JSON with labelled axes.
    data = json.loads(path.read_text())
    assert data["values"][1][2] == 5.0 and data["states"] == ["s0", "s1"]


def test_mismatched_tables_are_clear_errors(tmp_path):
    q = table()
    with pytest.raises(QTableMismatch, match="task 'toy' where 'other'"):
        q.check_fits("other", q.states, q.actions)
    with pytest.raises(QTableMismatch, match="states"):
        q.check_fits("toy", ["s0"], q.actions)
    with pytest.raises(QTableMismatch, match="actions"):
        q.check_fits("toy", q.states, ["a0", "a2", "a1"])
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(QTableMismatch, match="not a JSON"):
        QTable.load(tmp_path / "junk.json")
    with pytest.raises(QTableMismatch, match="shape"):
        QTable("toy", ["s0"], ["a0"], np.zeros((2, 2)))


def test_an_interrupted_save_leaves_the_old_file_whole(tmp_path, monkeypatch):
    path = tmp_path / "q.json"
    table(np.ones((2, 3))).save(path)
    before = path.read_text()

    def crash(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        table(np.zeros((2, 3))).save(path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["q.json"]  # no temporary file left behind


def test_epsilon_greedy_acts_at_random_at_its_share_of_the_steps():
    from marl_robobo.learning import epsilon_greedy_action, greedy_action

    values = np.array([0.0, 3.0, 1.0, 2.0, 0.5, -1.0])
    rng, same = np.random.default_rng(0), np.random.default_rng(0)
    assert all(epsilon_greedy_action(values, 0.0, rng) == 1 for _ in range(100))
    assert rng.random() == same.random()  # epsilon 0 with a unique best draws nothing
    actions = np.array([epsilon_greedy_action(values, 0.3, rng) for _ in range(6000)])
    # a random action is the greedy one a sixth of the time: 0.3 * 5 / 6 of the steps leave it
    assert abs(np.mean(actions != 1) - 0.25) < 0.02
    assert set(actions) == set(range(6))
    tied = np.array([1.0, 1.0, 0.0])
    assert {greedy_action(tied, rng) for _ in range(50)} == {0, 1}


def test_an_action_mask_keeps_greedy_and_random_choices_to_the_allowed_actions():
    values = np.array([[0.0, 3.0, 1.0], [2.0, 0.0, 5.0]])
    mask = np.array([[True, False, True], [True, True, False]])
    allowed = allowed_actions(mask)
    rng = np.random.default_rng(0)
    assert epsilon_greedy_action(values[0], 0.0, rng, allowed[0]) == 2 and epsilon_greedy_action(values[1], 0.0, rng, allowed[1]) == 0
    assert {epsilon_greedy_action(values[0], 1.0, rng, allowed[0]) for _ in range(300)} == {0, 2}
    held = values.copy()
    hold_masked_below(held, mask)
    assert held.tolist() == [[0.0, -1.0, 1.0], [2.0, 0.0, -1.0]]  # 1 below the state's lowest allowed value
    assert QTable("toy", ["s0", "s1"], ["a0", "a1", "a2"], held).greedy_policy() == {"s0": "a2", "s1": "a0"}
    with pytest.raises(ValueError, match="every state; states \\[1\\] allow none"):
        allowed_actions(np.array([[True, False, True], [False, False, False]]))
