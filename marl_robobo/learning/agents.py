"""Tabular Q-learning and SARSA agents that own their Q-table.

Q-learning (the default, Sutton and Barto)::

    Q(s, a) <- Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

``update_rule="paper_literal"`` applies the formula as the paper prints it, which subtracts
Q(s, a) twice (a typo, kept only for faithful reproduction)::

    Q(s, a) <- (1 - alpha) * Q(s, a) + alpha * (r + gamma * max_a' Q(s', a') - Q(s, a))

SARSA uses the action actually taken next, ``Q(s', a')``, in place of the max. A terminal
step bootstraps from nothing. Actions are chosen epsilon-greedily; ties between equal
values are broken at random with the agent's generator.

SARSA(lambda) (``trace_decay`` lambda > 0) carries each error back along the episode with
replacing eligibility traces (Singh and Sutton 1996), cleared at every episode's start::

    delta = r + gamma * Q(s', a') - Q(s, a)
    e(s, .) <- 0;  e(s, a) <- 1
    Q <- Q + alpha * delta * e;  e <- gamma * lambda * e

Where states alias situations that need different actions, a one-step value learns from
what follows one visit only; with traces the return of the whole visit reaches it, and
SARSA(lambda) finds good memoryless policies where one-step Q-learning does not (Loch and
Singh 1998).
"""

from __future__ import annotations

import numpy as np

from marl_robobo.learning.qtable import QTable

UPDATE_RULES = ("standard", "paper_literal")


def greedy_action(values: np.ndarray, rng: np.random.Generator) -> int:
    """The index of the largest value, a random one among ties."""
    best = np.flatnonzero(values == values.max())
    return int(best[0]) if len(best) == 1 else int(rng.choice(best))


def check_epsilon(epsilon: float) -> float:
    """``epsilon``, or a ValueError when it is no probability."""
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    return epsilon


def random_action(n_actions: int, rng: np.random.Generator, allowed: np.ndarray | None = None) -> int:
    """A uniformly random action index: of ``n_actions``, or of ``allowed`` where a mask limits them."""
    return int(rng.integers(n_actions)) if allowed is None else int(allowed[rng.integers(len(allowed))])


def epsilon_greedy_action(values: np.ndarray, epsilon: float, rng: np.random.Generator, allowed: np.ndarray | None = None) -> int:
    """A uniformly random action with probability ``epsilon``, else :func:`greedy_action`
    (with ``epsilon`` 0 no draw is made for it: the greedy policy's draws stay as they are);
    with ``allowed`` (the state's actions an action mask allows), both among those only."""
    if epsilon > 0.0 and rng.random() < epsilon:
        return random_action(len(values), rng, allowed)
    if allowed is None:
        return greedy_action(values, rng)
    return int(allowed[greedy_action(values[allowed], rng)])


def allowed_actions(mask: np.ndarray | None) -> list[np.ndarray] | None:
    """Each state's allowed action indices under an action mask (states x actions, True where
    allowed), or None without one; a ValueError when a state allows none."""
    if mask is None:
        return None
    empty = np.flatnonzero(~mask.any(axis=1))
    if len(empty):
        raise ValueError(f"an action mask must allow an action in every state; states {empty.tolist()} allow none")
    return [np.flatnonzero(row) for row in mask]


def hold_masked_below(values: np.ndarray, mask: np.ndarray | None, state: int | None = None) -> None:
    """Set each masked action's value 1 below the lowest allowed one of its state (of
    ``state``, or of every state), so that a greedy choice anywhere never takes it."""
    if mask is None:
        return
    for s in range(len(values)) if state is None else (state,):
        if not mask[s].all():
            values[s, ~mask[s]] = values[s, mask[s]].min() - 1.0


class QLearningAgent:
    """Off-policy TD control with a Q-table."""

    algorithm = "q_learning"

    def __init__(
        self,
        table: QTable,
        alpha: float = 0.1,
        gamma: float = 0.9,
        update_rule: str = "standard",
        rng: np.random.Generator | None = None,
    ):
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if update_rule not in UPDATE_RULES:
            raise ValueError(f"update_rule must be one of {UPDATE_RULES}, got {update_rule!r}")
        self.table, self.alpha, self.gamma, self.update_rule = table, alpha, gamma, update_rule
        self.rng = rng if rng is not None else np.random.default_rng()
        table.hyperparameters.update(algorithm=self.algorithm, alpha=alpha, gamma=gamma, update_rule=update_rule)

    @property
    def q(self) -> np.ndarray:
        return self.table.values

    def begin_episode(self) -> None:
        """An episode starts: nothing carries over from the last one (see :class:`SarsaAgent`)."""

    def act(self, state: int, epsilon: float = 0.0) -> int:
        """Epsilon-greedy: a uniformly random action with probability epsilon, else the greedy one."""
        return epsilon_greedy_action(self.q[state], epsilon, self.rng)

    def _apply(self, state: int, action: int, target: float) -> float:
        q = self.q
        error = target - q[state, action]
        if self.update_rule == "standard":
            q[state, action] += self.alpha * error
        else:
            q[state, action] = (1.0 - self.alpha) * q[state, action] + self.alpha * error
        return float(error)

    def update(
        self, state: int, action: int, reward: float, next_state: int, terminal: bool, next_action: int | None = None
    ) -> float:
        """One Q-learning update; returns the TD error. ``next_action`` is ignored (Q-learning
        bootstraps from the best next value), so one loop can drive Q-learning and SARSA alike."""
        bootstrap = 0.0 if terminal else self.gamma * self.q[next_state].max()
        return self._apply(state, action, reward + bootstrap)


class SarsaAgent(QLearningAgent):
    """On-policy TD control: bootstraps from the next action the agent actually takes; with
    ``trace_decay`` (lambda, 0 to 1), SARSA(lambda) with replacing traces (see the module's
    docstring). Call :meth:`begin_episode` at every episode's start."""

    algorithm = "sarsa"

    def __init__(self, table: QTable, alpha: float = 0.1, gamma: float = 0.9, update_rule: str = "standard",
                 rng: np.random.Generator | None = None, trace_decay: float = 0.0):  # fmt: skip
        super().__init__(table, alpha, gamma, update_rule, rng)
        if not 0.0 <= trace_decay <= 1.0:
            raise ValueError(f"trace_decay must be in [0, 1], got {trace_decay}")
        if trace_decay and update_rule != "standard":
            raise ValueError(f"eligibility traces need the standard update rule, got {update_rule!r}")
        self.trace_decay, self._traces = trace_decay, None
        if trace_decay:
            self._traces = np.zeros_like(table.values)
            table.hyperparameters["trace_decay"] = trace_decay

    def begin_episode(self) -> None:
        if self._traces is not None:
            self._traces[:] = 0.0

    def update(self, state: int, action: int, reward: float, next_state: int, terminal: bool, next_action: int) -> float:
        bootstrap = 0.0 if terminal else self.gamma * self.q[next_state, next_action]
        if self._traces is None:
            return self._apply(state, action, reward + bootstrap)
        error = reward + bootstrap - self.q[state, action]
        traces = self._traces
        traces[state] = 0.0
        traces[state, action] = 1.0
        self.q[...] += self.alpha * error * traces
        traces *= self.gamma * self.trace_decay
        return float(error)
