"""Evaluation: a learned table's greedy policy, or a baseline, run by the same code.

Policies see what a real robot's controller would: the discrete state and the step's info
(IR readings, the blob). The baselines are a uniformly random policy and a hand-written
Braitenberg-style controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from marl_robobo.envs.single_agent import RoboboTaskEnv
from marl_robobo.learning import QTable, greedy_action
from marl_robobo.tasks.metrics import EpochMetrics
from marl_robobo.training import ENVS, SINGLE, epoch_seed, load_tables


class TablePolicy:
    """The greedy policy of a Q-table (random among tied values)."""

    def __init__(self, table: QTable):
        self.table = table
        self.name = "learned"

    def check(self, env: RoboboTaskEnv) -> None:
        self.table.check_fits(env.task.name, env.task.states, [a.name for a in env.task.actions])

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        return greedy_action(self.table.values[state], rng)


class RandomPolicy:
    name = "random"

    def check(self, env: RoboboTaskEnv) -> None:
        self.n = env.action_space.n

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        return int(rng.integers(self.n))


@dataclass
class BraitenbergPolicy:
    """Steer away from the stronger side's IR and towards a seen blob; else drive on.

    It reacts from ``reach`` times as far as the task's IR threshold (a reading that much
    lower). Blocked ahead, it reverses along an arc that swings its front away from the
    stronger side, for up to ``escape_steps`` steps while the front stays blocked. For
    foraging without a blob in view it arcs left, searching.
    """

    name: str = "braitenberg"
    escape_steps: int = 5
    reach: float = 0.5

    def check(self, env: RoboboTaskEnv) -> None:
        self.ir = env.task.ir
        self.actions = [a.name for a in env.task.actions]
        self.search = env.task.needs_camera
        self._escape, self._escape_action = 0, "back_left"

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        readings, blob, t = info["ir"], info.get("blob"), self.ir.threshold * self.reach
        left, right = self.ir.strongest(readings, "left"), self.ir.strongest(readings, "right")
        blocked = self.ir.strongest(readings, "front") > t or (left > t and right > t)
        if blob is not None:
            name = "up_left" if blob.x < 1 / 3 else "up_right" if blob.x > 2 / 3 else "forwards"
        elif blocked:
            if not self._escape:  # back_left swings the front right, away from the left
                self._escape, self._escape_action = self.escape_steps, "back_left" if left > right else "back_right"
            self._escape -= 1
            name = self._escape_action
        elif left > t or right > t:
            name = "up_right" if left > right else "up_left"
        else:
            name = "up_left" if self.search else "forwards"
        if not blocked:
            self._escape = 0
        return self.actions.index(name)


def evaluate(
    policy, task: str, scenario: str, episodes: int, steps: int, seed: int = 0, env_options: dict | None = None
) -> pd.DataFrame:
    """Run ``policy`` for ``episodes`` episodes of up to ``steps`` steps; one metrics row each."""
    env = ENVS[task](scenario=scenario, max_steps=steps, **(env_options or {}))
    policy.check(env)
    rows = []
    for episode in range(episodes):
        rng = np.random.default_rng(epoch_seed(seed, episode, 2))
        metrics = EpochMetrics()
        state, info = env.reset(seed=epoch_seed(seed, episode, 3))
        while True:
            state, reward, terminated, truncated, info = env.step(policy.act(state, info, rng))
            metrics.add(reward, info, env.coverage.share)
            if terminated or truncated:
                break
        rows.append({"task": task, "scenario": env.scenario.name, "policy": policy.name, "seed": seed, "episode": episode, **metrics.row()})
    return pd.DataFrame(rows)


def evaluate_runs(protocol, runs, steps: int | None = None, progress: bool = True) -> pd.DataFrame:
    """Greedy evaluation of the tables of finished runs ``[(seed, run_dir), ...]`` on the
    protocol's evaluation scenarios, beside the baselines (random, and Braitenberg for the
    single-robot tasks), with the same seeds; one row per episode (and agent), ``run`` naming
    the training seed."""
    from tqdm import tqdm

    from marl_robobo.multi import evaluate_chase

    ev = protocol.evaluation
    steps = steps or ev.steps
    tables_of = {seed: load_tables(run_dir) for seed, run_dir in runs}
    frames = []
    for scenario in tqdm(ev.scenarios, desc="evaluating", unit="scenario", leave=False, disable=not progress):
        for seed, tables in tables_of.items():
            if protocol.task == "predator_prey":
                for policy in ("learned", "random"):
                    frame = evaluate_chase(tables, scenario, ev.episodes, steps, 1000 + seed, protocol.env, policy)
                    frames.append(frame.assign(run=seed))
                continue
            for policy in (TablePolicy(tables[SINGLE]), RandomPolicy(), BraitenbergPolicy()):
                frame = evaluate(policy, protocol.task, scenario, ev.episodes, steps, 1000 + seed, protocol.env)
                frames.append(frame.assign(run=seed))
    table = pd.concat(frames, ignore_index=True)
    table.insert(1, "protocol", protocol.name)
    return table


def render_episode(
    policy, task: str, scenario, steps: int, seed: int = 0, size: int = 360, env_options: dict | None = None,
    progress: bool = False,
) -> list[np.ndarray]:  # fmt: skip
    """RGB frames (top-down view and camera) of one episode of a single-robot policy."""
    from tqdm import tqdm

    env = ENVS[task](scenario=scenario, max_steps=steps, render_mode="rgb_array", render_size=size, **(env_options or {}))
    policy.check(env)
    rng = np.random.default_rng(seed)
    state, info = env.reset(seed=seed)
    frames = [env.render()]
    for _ in tqdm(range(steps), desc=f"render {task}", unit="step", leave=False, disable=not progress):
        state, _, terminated, truncated, info = env.step(policy.act(state, info, rng))
        frames.append(env.render())
        if terminated or truncated:
            break
    return frames


def avoidance_by_run(table: pd.DataFrame, crash_limit: float = 2.0, coverage_factor: float = 1.5) -> pd.DataFrame:
    """Per training run of an obstacle-avoidance evaluation (from :func:`evaluate_runs`): the
    learned table's crashes per 1000 steps on each map and its coverage there as a multiple
    of the random policy's (both means over episodes), then the verdict: ``safe`` (at most
    ``crash_limit`` crashes on every map) and ``explores`` (``coverage_factor`` times random's
    coverage on every map). The means over seeds hide a run that fails on one map."""
    by = table.groupby(["policy", "run", "scenario"])[["crashes_per_1000_steps", "coverage"]].mean()
    learned = by.loc["learned"]
    random_coverage = by.loc["random", "coverage"].groupby("scenario").mean()
    crashes = learned["crashes_per_1000_steps"].unstack("scenario")
    coverage = learned["coverage"].unstack("scenario") / random_coverage
    verdict = pd.DataFrame({"safe": (crashes <= crash_limit).all(axis=1), "explores": (coverage >= coverage_factor).all(axis=1)})
    return pd.concat({"crashes per 1000 steps": crashes.round(2), "coverage / random": coverage.round(2), "verdict": verdict}, axis=1)
