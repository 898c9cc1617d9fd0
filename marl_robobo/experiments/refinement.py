"""Rollout refinement: choosing a greedy policy by running it whole, after Q-learning.

The paper's 7 obstacle states alias situations that need different actions, and a one-step
value cannot tell an action that is fine once from one that fails when it is repeated every
time the state comes back: Q-learning over them often ends with a greedy policy that shuttles
in front of a wall, or that is caught in a loop of contacts from some start poses. In foraging,
food close in front can leave the camera's view just before the robot touches it (the IR
sensors do not see food), and the robot is then in "last seen left" or "right", where turning
back is right for food that left the view at a side: many runs learn to hover in front of food
instead of eating it. A rollout of the whole greedy policy sees all of these. A
protocol's ``[refine]`` table turns this on:

1. ``restarts`` Q-learning runs of the protocol's stages (restart 0 with the run's own seed),
   each an ordinary resumable run in ``restart<k>/`` of the run directory;
2. every restart's greedy policy is scored, and the best one is improved by ``rounds`` of
   coordinate ascent: for each state in turn, the six policies that differ from the current
   one only in that state are scored, and the state takes the best action (it keeps its
   action unless another scores strictly more). A climb stops early when a round changes
   nothing;
3. if the improved policy scores under ``target`` (by default 1: no better than a random walk,
   net of crashes), the next-best restart climbs too, and so on until one reaches it
   or none is left; the best improved policy is kept. A safe shuttler is a local optimum that
   the climb seldom leaves, while a restart that crashes often can be a few actions from a
   good policy. Climbing from every restart regardless picks, among more candidates, the one
   luckiest on the scoring start poses, which is less safe on others;
4. with ``[refine.polish]`` rounds (:class:`PolishSpec`), the kept policy climbs once more,
   scored on longer rollouts from start poses of its own.

With ``mirror = true`` a climb moves a state and its mirror image together (``object_left``
and ``object_right``, ``target_far_left`` and ``target_far_right``: see :func:`mirror_pairs`),
the one taking an action and the other that action's mirror image (``up_left`` and
``up_right``): the robot is left-right symmetric, and the climb looks among symmetric
policies, each candidate judged on the visits to both states where climbing them apart judges
each state's action on its own visits. A state that is its own mirror image (``object_front``,
``nothing``) climbs alone; the current policy, which need not be symmetric, is kept unless a
candidate scores more.

With ``confirm = N``, a climb adopts a state's best candidate only if it also scores more
than the current policy over N start poses (and maps) of their own: a round compares a few
dozen candidates on the same starts, and where their differences are of the order of the
scoring's noise some beat the current policy there by luck alone, a change that the next
starts do not bear out. The rows of phase ``round_confirm`` (``polish_confirm``) hold both
scores of each confirmation; a state whose candidate is turned down keeps its action, held a
float step above the candidate's score in its row.

With ``fresh_starts = true``, every round after a climb's first scores on start poses (and
maps) of its own, the next ``starts`` of the same stream: on fixed starts the rounds go on
adopting the changes that win there by luck, and what one round adopted by luck the next can
undo on starts that do not favour it, though fresh noise makes changes of its own (in
``foraging_general`` each round changed more states than the last: see the README). The rows'
``round`` tells which starts scored them.

With ``symmetrize = N`` in ``[refine.polish]``, a last check follows the polish: the robot is
left-right symmetric, and where two mirror-image states take actions that are not mirror
images (``target_far_left`` ``up_left`` but ``target_far_right`` ``forwards``), one of the
two is likely the worse. The policy and its two symmetric versions (each state's action,
mirrored, given to the other) are scored over N start poses (and maps) of their own, more
than a climb can afford for each of its candidates, and the best is kept: three policies a
pair, where a mirrored climb compares six at every state (see :func:`symmetrize`).

A policy's score is what the task aims at: for obstacle avoidance, the share of the free cells
it covers, for foraging, the food it eats per step (``foraging_measure = "food_per_step"``) or
how soon it has eaten all of it (``"steps_to_all_food"``, or ``"log_steps_to_all_food"``: see
:class:`PolicyScorer`), for the chase, how soon the predator catches its scripted prey
(:class:`ChaseScorer`; a protocol whose prey learns too, or with more than one predator, has
no refinement); as a
multiple of what a random walk reaches on the same maps from the same starts, minus
``crash_cost`` per crash; over ``starts`` episodes of ``steps`` steps on each of the stages'
maps (or of the ``scenarios`` named), from the same start poses (and food) for every policy.
With ``epsilon``, the policy scored takes a uniformly random action at that share of the steps
(drawn from each start's own generator): the table is chosen for a controller that dithers,
as ``evaluate --epsilon`` and ``deploy --epsilon`` run it. The refined table's row for each
state holds the six scores of the last time that state was compared, so its greedy policy is
the refined one and a real-robot script reads it as any Q-table. (A state the rollouts never
reach scores the same for all six; it keeps its action, a float step above the others.)
Under a task's action mask (obstacle avoidance's ``mask_reverse_behind``, ``keep_turning``, ``mask_bad_decisions``), each restart's
greedy policy is read among the allowed actions, the climbs compare only those, and the
masked actions' values lie below the allowed ones in the refined table.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from marl_robobo.learning import QTable, allowed_actions, hold_masked_below, random_action
from marl_robobo.learning.qtable import write_json_atomic


def _positive_count(default: int):
    return field(default=default, metadata={"min": 0, "strict": True})


@dataclass(frozen=True)
class RolloutSpec:
    """What a climb is and what it scores policies on, shared by :class:`RefineSpec` and its
    :class:`PolishSpec`: ``rounds`` of coordinate ascent, each policy scored over ``starts``
    episodes of ``steps`` steps on each of ``scenarios`` (none named: every stage's map), less
    ``crash_cost`` per crash (in units of a random walk's measure), by the foraging measure
    named, dithering at ``epsilon`` of the steps (see :class:`PolicyScorer`). With ``confirm``,
    a state's best candidate replaces the current action only if it also scores more over
    ``confirm`` other start poses (and maps): with a few dozen candidates a round, some beat the
    current policy on the starts by luck alone, and a second set of starts can turn those down,
    though a noisy one turns down real improvements too (see :func:`_ascend` and the README)."""

    rounds: int = field(default=0, metadata={"min": 0, "strict": False})
    starts: int = _positive_count(4)
    steps: int = _positive_count(500)
    crash_cost: float = field(default=0.5, metadata={"min": 0, "strict": False})
    scenarios: tuple[str, ...] = ()
    foraging_measure: Literal["food_per_step", "steps_to_all_food", "log_steps_to_all_food"] = "food_per_step"
    epsilon: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0, "strict": False})  # scores the table dithering
    mirror: bool = False  # a state and its mirror image climb together, to mirrored actions
    confirm: int = field(default=0, metadata={"min": 0, "strict": False})  # start poses a change must also win on (0: none)
    fresh_starts: bool = False  # every round after the first scores on start poses (and maps) of its own


@dataclass(frozen=True)
class PolishSpec(RolloutSpec):
    """A last climb of the refined policy (``rounds`` of coordinate ascent, none by default),
    scored on rollouts of its own: other start poses (and maps), and as many and as long as
    the evaluation's. The restarts' climbs compare many policies and score them cheaply; this
    one compares a few dozen, and a longer scoring ranks them closer to how they fare on maps
    never seen."""

    starts: int = _positive_count(16)
    steps: int = _positive_count(1000)
    symmetrize: int = field(default=0, metadata={"min": 0, "strict": False})  # start poses of a last symmetry check (0: none)


@dataclass(frozen=True)
class RefineSpec(RolloutSpec):
    """``restarts`` Q-learning runs, the best one's greedy policy climbed (and the next-best
    ones' while a climb scores under ``target``), then the ``polish``."""

    restarts: int = field(default=1, metadata={"min": 1, "strict": False})
    target: float = 1.0  # a climb scoring less sends the next-best restart climbing
    polish: PolishSpec = PolishSpec()

    @property
    def active(self) -> bool:
        return self.restarts > 1 or self.rounds > 0 or self.polish.rounds > 0


class PolicyScorer:
    """Scores deterministic policies (one action index per state) on fixed start poses.

    What an episode measures is the task's aim: in foraging, the food eaten per step (an
    episode ends when all is eaten, so eating fast scores more); otherwise the share of the
    free cells covered. A policy's score on a map is its mean measure over the starts as a
    multiple of a random walk's, less ``crash_cost`` times its mean crashes per episode.

    With ``foraging_measure="steps_to_all_food"`` an episode measures the steps to eat all
    the food instead, an unfinished one extrapolated at its own rate (``steps * count /
    eaten``, one item counted when it ate none), and the score is a random walk's mean over
    the starts divided by the policy's. A mean of times weighs the slow episodes, where the
    mean of rates weighs the fast ones: it favours the policy that finishes everywhere over
    the one that eats the easy food quickest, which is what a held-out rate of finished
    episodes asks for. ``"log_steps_to_all_food"`` takes geometric means of the same times
    instead: a tenth off a quick episode counts as much as a tenth off a slow one, which is
    what a ratio of median times asks for.
    """

    def __init__(self, envs: list, start_seeds: list[int], steps: int, crash_cost: float, foraging_measure: str = "food_per_step",
                 epsilon: float = 0.0):  # fmt: skip
        self.envs, self.start_seeds, self.steps, self.crash_cost, self.epsilon = envs, start_seeds, steps, crash_cost, epsilon
        self.by_time = foraging_measure in ("steps_to_all_food", "log_steps_to_all_food")
        self._centre = _geometric_mean if foraging_measure == "log_steps_to_all_food" else np.mean
        # a task's action mask: the climbs compare only allowed actions, and a dithering policy draws among them
        self.mask = getattr(getattr(envs[0], "task", None), "action_mask", None)
        self._allowed = allowed_actions(self.mask)
        self.scores: dict[tuple[int, ...], float] = {}
        # what a random walk reaches on each map from the same starts (at least one cell, or one
        # item in the whole episode): the unit of the measure
        self.random_unit = [max(self._mean(env, [self._episode(env, s, None)[0] for s in start_seeds]), self._least(env)) for env in envs]

    def __call__(self, policy) -> float:
        key = tuple(int(a) for a in policy)
        if key not in self.scores:
            if not self.by_time:  # one mean over every episode, as before there was a choice: the same tables
                episodes = [(unit, self._episode(env, s, key)) for env, unit in zip(self.envs, self.random_unit) for s in self.start_seeds]
                self.scores[key] = float(np.mean([measure / unit - self.crash_cost * crashes for unit, (measure, crashes) in episodes]))
            else:
                per_map = []
                for env, unit in zip(self.envs, self.random_unit):
                    measures, crashes = np.array([self._episode(env, s, key) for s in self.start_seeds]).T
                    ratio = unit / self._mean(env, measures) if self._timed(env) else measures.mean() / unit
                    per_map.append(ratio - self.crash_cost * crashes.mean())
                self.scores[key] = float(np.mean(per_map))
        return self.scores[key]

    def _timed(self, env) -> bool:
        return self.by_time and bool(env.scenario.food.count)

    def _mean(self, env, measures: list[float]) -> float:
        """The mean of a map's measures over the starts: geometric for log times."""
        return float(self._centre(measures) if self._timed(env) else np.mean(measures))

    def _least(self, env) -> float:
        if self._timed(env):
            return 0.0  # a time: a random walk's is at least a step
        return 1 / self.steps if env.scenario.food.count else 1 / env.coverage.free.sum()

    def _episode(self, env, seed: int, policy: tuple[int, ...] | None) -> tuple[float, int]:
        """The measure and the crashes of one episode; ``policy`` None acts at random."""
        state, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        crashes = eaten = steps = 0
        for steps in range(1, self.steps + 1):
            state, _, terminated, truncated, info = env.step(self._action(policy, state, rng, env.action_space.n))
            crashes += bool(info["crash"])
            eaten += info.get("food_eaten", 0)
            if terminated or truncated:
                break
        if self._timed(env):
            count = env.scenario.food.count
            return (steps if eaten >= count else steps * count / max(eaten, 1)), crashes
        return (eaten / steps if env.scenario.food.count else env.coverage.share), crashes

    def _action(self, policy: tuple[int, ...] | None, state: int, rng: np.random.Generator, n_actions: int) -> int:
        """The policy's action in ``state``, or a uniformly random one: always without a policy
        (a random walk, the unit), at ``epsilon`` of the steps with one (an allowed one)."""
        if policy is None:
            return random_action(n_actions, rng)
        if not (self.epsilon and rng.random() < self.epsilon):
            return policy[state]
        return random_action(n_actions, rng, self._allowed[state] if self._allowed is not None else None)


class ChaseScorer(PolicyScorer):
    """Scores a predator's deterministic policies in the chase, the prey scripted. An episode
    measures the steps until every prey is caught (one that does not get there counts its
    whole length, ``steps``) and the crashes (contacts with a wall or an obstacle begun); a
    policy's score on a map is a random walk's mean time over the starts divided by its own,
    less ``crash_cost`` times its mean crashes per episode, as :class:`PolicyScorer` scores the
    time to eat all the food. The environments' one agent is the policy's predator."""

    def __init__(self, envs: list, start_seeds: list[int], steps: int, crash_cost: float, epsilon: float = 0.0):
        for env in envs:
            if len(env.possible_agents) != 1:
                raise ValueError(f"a chase is scored with one learning agent, the prey scripted; {env.scenario.name} has "
                                 f"{env.possible_agents}")  # fmt: skip
        super().__init__(envs, start_seeds, steps, crash_cost, "steps_to_all_food", epsilon)

    def _timed(self, env) -> bool:
        return True

    def _episode(self, env, seed: int, policy: tuple[int, ...] | None) -> tuple[float, int]:
        observations, _ = env.reset(seed=seed)
        (agent,) = env.possible_agents
        rng = np.random.default_rng(seed)
        crashes, touching = 0, False
        for steps in range(1, self.steps + 1):
            action = self._action(policy, int(observations[agent]), rng, env.action_space(agent).n)
            observations, _, _, _, infos = env.step({agent: action})
            crashes += infos[agent]["touching"] and not touching
            touching = infos[agent]["touching"]
            if not env.agents:
                break
        return (steps if env.captured == len(env.prey) else self.steps), crashes


def refine(tables: list[QTable], scorer: PolicyScorer, rounds: int, target: float = 1.0, bar=None,
           state_file: Path | None = None, mirror: bool = False, confirm: PolicyScorer | None = None,
           fresh: Callable[[int], PolicyScorer] | None = None) -> tuple[QTable, pd.DataFrame]:  # fmt: skip
    """The restarts' greedy policies, improved by coordinate ascent from the best-scoring one
    down until one reaches ``target``, and the best of the improved ones (see the module's
    docstring); returns the refined table and one row per scored policy. With ``state_file``,
    every finished climb is saved there, and climbs found there are not made again (scores
    are deterministic, so a resumed refinement ends where an uninterrupted one does). With
    ``mirror``, the climbs move mirrored states together; with ``confirm``, a change is adopted
    only if it scores more there too; with ``fresh``, round r >= 1 of a climb scores on
    ``fresh(r)``'s rollouts (the climbs are compared on ``scorer``'s)."""
    rows, restart_scores = [], []
    for k, table in enumerate(tables):
        restart_scores.append(scorer(_held(table.values, scorer.mask).argmax(axis=1)))
        rows.append({"phase": "restart", "restart": k, "round": -1, "state": "", "action": "", "score": restart_scores[-1]})
    climbs: dict[int, tuple[float, QTable]] = {}
    saved = json.loads(state_file.read_text()) if state_file is not None and state_file.exists() else {"climbs": []}
    for k in sorted(range(len(tables)), key=lambda k: -restart_scores[k]):
        if saved["climbs"] and saved["climbs"][0]["restart"] == k:
            climb = saved["climbs"].pop(0)
            rows += climb["rows"]
            climbs[k] = (climb["score"], QTable.from_dict(climb["table"], str(state_file)))
        else:
            climbed = _ascend(tables[k], k, scorer, rounds, rows, mirror=mirror, confirm=confirm, fresh=fresh)
            climbs[k] = (scorer(climbed.values.argmax(axis=1)), climbed)
            if state_file is not None:
                done = [{"restart": j, "score": score, "table": table.to_dict(),
                         "rows": [r for r in rows if r["phase"] in ("round", "round_confirm") and r["restart"] == j]}
                        for j, (score, table) in climbs.items()]  # fmt: skip
                write_json_atomic(state_file, {"climbs": done})
        if bar is not None:
            bar.update()
        if climbs[k][0] >= target:
            break
    best = max(climbs, key=lambda k: (climbs[k][0], -k))
    score, refined = climbs[best]
    refined.metadata["refined"] = {"from_restart": best, "score": score, "restart_scores": restart_scores,
                                   "refined_scores": {str(k): climbs[k][0] for k in sorted(climbs)}}  # fmt: skip
    return refined, pd.DataFrame(rows)


def polish(table: QTable, scorer: PolicyScorer, rounds: int, bar=None, mirror: bool = False,
           confirm: PolicyScorer | None = None, fresh: Callable[[int], PolicyScorer] | None = None) -> tuple[QTable, pd.DataFrame]:  # fmt: skip
    """The refined ``table`` climbed again for ``rounds`` rounds on ``scorer``'s rollouts (see
    :class:`PolishSpec`; with ``mirror``, mirrored states together; with ``confirm``, a change
    adopted only if it scores more there too; with ``fresh``, round r >= 1 on ``fresh(r)``'s);
    returns it and one row per scored policy (phase ``"polish"``, and ``"polish_confirm"``).
    Its ``refined`` metadata gains ``polish``: the scores before and after, on ``scorer``'s
    rollouts."""
    rows: list = []
    before = scorer(table.values.argmax(axis=1))
    polished = _ascend(table, table.metadata["refined"]["from_restart"], scorer, rounds, rows, "polish", bar, mirror, confirm, fresh)
    polished.metadata["refined"] = {**table.metadata["refined"],
                                    "polish": {"score_before": before, "score": scorer(polished.values.argmax(axis=1))}}  # fmt: skip
    return polished, pd.DataFrame(rows)


def symmetrize(table: QTable, scorer: PolicyScorer, bar=None) -> tuple[QTable, pd.DataFrame]:
    """The symmetry check (see the module's docstring): for each pair of mirror-image states
    whose actions are not mirror images, in the table's order, the policy and its two
    symmetric versions (each state's action, mirrored, given to the other) are scored on
    ``scorer``'s rollouts, and the best is kept (the policy as it is unless another scores
    strictly more). A state that changes takes its new action a float step above its row's
    best; ``bar``, if given, moves on at every pair. Returns the table and one row per scored
    policy (phase ``"symmetrize"``, the pair's states and actions joined by "/"). Its
    ``refined`` metadata gains ``symmetrize``: the scores before and after, on ``scorer``'s
    rollouts, and the states changed."""
    values, states, actions = table.values.copy(), table.states, table.actions
    policy = values.argmax(axis=1)
    flip = mirror_pairs(actions)
    allowed = scorer._allowed or [range(len(actions))] * len(states)
    before, rows, changed = scorer(policy), [], {}
    restart = table.metadata.get("refined", {}).get("from_restart", 0)
    for s, m in mirror_pair_indices(states):
        if bar is not None:
            bar.update()
        if flip[policy[s]] == policy[m]:
            continue
        candidates = [policy]
        for source, target in ((s, m), (m, s)):  # the target takes the source's action, mirrored
            if flip[policy[source]] in allowed[target]:
                candidates.append(policy.copy())
                candidates[-1][target] = flip[policy[source]]
        scores = [scorer(c) for c in candidates]
        rows += [{"phase": "symmetrize", "restart": restart, "round": -1, "state": f"{states[s]}/{states[m]}",
                  "action": f"{actions[c[s]]}/{actions[c[m]]}", "score": score} for c, score in zip(candidates, scores)]  # fmt: skip
        best = int(np.argmax(scores))  # the first of equals: the policy as it is
        if best:
            target = m if candidates[best][m] != policy[m] else s
            policy = candidates[best]
            values[target, policy[target]] = np.nextafter(values[target].max(), np.inf)
            changed[states[target]] = actions[policy[target]]
    metadata = dict(table.metadata)
    metadata["refined"] = {**metadata.get("refined", {}), "symmetrize": {"score_before": before, "score": scorer(policy), "changed": changed}}
    return QTable(table.task, states, actions, values, dict(table.hyperparameters), metadata), pd.DataFrame(rows)


def _geometric_mean(values) -> float:
    return float(np.exp(np.mean(np.log(values))))


def _held(values: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """A copy of a table's values whose greedy policy keeps to ``mask`` (no mask: as they are)."""
    values = values.copy()
    hold_masked_below(values, mask)
    return values


_MIRRORED = {"left": "right", "right": "left", "cw": "ccw", "ccw": "cw"}


def mirror_label(label: str) -> str:
    """A state's or an action's label in the mirror: left and right (cw and ccw) swapped; one
    that names both sides (``object_back_left_and_right``) is its own mirror image."""
    words = label.split("_")
    if {"left", "right"} <= set(words):
        return label
    return "_".join(_MIRRORED.get(word, word) for word in words)


def mirror_pairs(labels: tuple[str, ...]) -> list[int]:
    """Each label's mirror image, by index (its own where it has none): ``object_left``'s is
    ``object_right``, ``up_left``'s ``up_right``, ``object_front``'s itself. A ValueError
    names a label whose mirror image is not among ``labels``."""
    missing = [label for label in labels if mirror_label(label) not in labels]
    if missing:
        raise ValueError(f"no mirror image for {missing} among {list(labels)}: a mirrored climb needs each left with its right")
    return [labels.index(mirror_label(label)) for label in labels]


def mirror_pair_indices(labels: tuple[str, ...]) -> list[tuple[int, int]]:
    """The (state, its mirror image) index pairs of ``labels`` that are not their own mirror
    image, each pair once, in order."""
    return [(s, m) for s, m in enumerate(mirror_pairs(labels)) if m > s]


def _ascend(base: QTable, restart: int, scorer: PolicyScorer, rounds: int, rows: list, phase: str = "round", bar=None,
            mirror: bool = False, confirm: PolicyScorer | None = None, fresh: Callable[[int], PolicyScorer] | None = None) -> QTable:  # fmt: skip
    """Coordinate ascent from ``base``'s greedy policy; each state's row becomes its six scores
    (those of its allowed actions under the scorer's action mask, the masked ones held below
    them; ``bar``, if given, moves on at every state). With ``mirror``, a state and its mirror
    image move together, to mirrored actions (see the module's docstring). With ``confirm``, a
    state's best candidate is adopted only if it also scores more than the current policy
    there (rows of phase ``<phase>_confirm`` hold both scores); one turned down keeps its row's
    score, and the kept action is held a float step above it. With ``fresh``, round r >= 1
    scores on ``fresh(r)``'s rollouts instead of ``scorer``'s."""
    values = _held(base.values, scorer.mask)  # the climb starts from the greedy policy among the allowed actions
    policy = values.argmax(axis=1)
    n_states, n_actions = values.shape
    allowed = scorer._allowed or [np.arange(n_actions)] * n_states
    twin = mirror_pairs(base.states) if mirror else list(range(n_states))
    flip = mirror_pairs(base.actions) if mirror else list(range(n_actions))
    for round_ in range(rounds):
        changed = False
        if fresh is not None and round_:
            scorer = fresh(round_)
        for s in range(n_states):
            m = twin[s]
            if m < s:  # climbed with its mirror image
                continue
            # a candidate sets s to a and its mirror image to a's; under a mask, both allowed
            candidates = [a for a in allowed[s] if m == s or flip[a] in allowed[m]]
            scores = np.full(n_actions, -np.inf)
            scores[candidates] = [scorer(_with(policy, s, a, m, flip)) for a in candidates]
            current = scorer(policy)  # a pair's current policy need not be among the symmetric candidates
            candidate, adopted = _with(policy, s, int(scores.argmax()), m, flip), scores.max() > current
            if adopted and confirm is not None:  # the best candidate scores more on other starts too, or is turned down
                adopted = confirm(candidate) > confirm(policy)
                rows += [{"phase": f"{phase}_confirm", "restart": restart, "round": round_, "state": base.states[s],
                          "action": base.actions[compared[s]], "score": confirm(compared)} for compared in (policy, candidate)]  # fmt: skip
            if adopted:
                policy, changed = candidate, True
            rows_of = {s: scores} if m == s else {s: scores, m: scores[flip]}  # m's action b: s takes b's mirror image
            for state, row in rows_of.items():
                if not adopted:  # the kept policy's own score, at least every candidate's
                    row[policy[state]] = current
                values[state] = row
                hold_masked_below(values, scorer.mask, state)
                others = np.delete(row, policy[state]).max()
                if others >= row[policy[state]]:  # a tie, or a candidate turned down, keeps its action
                    values[state, policy[state]] = np.nextafter(others, np.inf)
                rows += [{"phase": phase, "restart": restart, "round": round_, "state": base.states[state],
                          "action": base.actions[a], "score": float(row[a])} for a in np.flatnonzero(np.isfinite(row))]  # fmt: skip
            if bar is not None:
                bar.update(len(rows_of))
        if not changed:
            break
    return QTable(base.task, base.states, base.actions, values, dict(base.hyperparameters), dict(base.metadata))


def _with(policy: np.ndarray, s: int, a: int, m: int, flip: list[int]) -> np.ndarray:
    """``policy`` with state ``s`` taking action ``a``, and its mirror image ``m`` (another
    state) a's mirror image."""
    changed = policy.copy()
    if m != s:
        changed[m] = flip[a]
    changed[s] = a
    return changed
