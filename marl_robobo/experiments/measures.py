"""Each task's own measures of an evaluation, and the evaluation of a run's tables.

| task | measure | better | over episodes |
|---|---|---|---|
| obstacle avoidance | ``crashes_per_1000_steps`` | lower | mean |
| obstacle avoidance | ``coverage`` (share of free cells) | higher | mean |
| foraging | ``steps_to_all_food`` | lower | median; an episode that leaves food counts its whole budget |
| foraging | ``food_per_1000_steps`` | higher | mean |
| predator-prey | ``capture_rate`` (the share of the prey caught: with one, episodes with a capture) | higher | mean |
| predator-prey | ``time_to_capture`` (steps until the last prey is caught) | lower | median; an episode that leaves a prey free counts its budget |

With several prey the predators score as a team (:func:`chase_outcomes`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from marl_robobo.experiments.evaluation import evaluate, evaluate_chase
from marl_robobo.experiments.policies import TablePolicy
from marl_robobo.experiments.runs import SINGLE
from marl_robobo.learning import check_epsilon

if TYPE_CHECKING:
    from marl_robobo.analysis.stats import Estimate

#: Per task, measure -> (which way is better, how episodes are summarised).
MEASURES: dict[str, dict[str, tuple[str, str]]] = {
    "obstacle_avoidance": {"crashes_per_1000_steps": ("lower", "mean"), "coverage": ("higher", "mean")},
    "foraging": {"steps_to_all_food": ("lower", "median"), "food_per_1000_steps": ("higher", "mean")},
    "predator_prey": {"capture_rate": ("higher", "mean"), "time_to_capture": ("lower", "median")},
}


def chase_outcomes(table: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """One row per episode (``by`` names it) of a chase's evaluation table: ``captured``, the
    share of the arena's prey caught (with one prey, 0 or 1), ``time_to_capture``, the steps
    until the last was caught (NaN: one was not), and ``steps``, the episode's length. The
    predators' episode ends when the last prey is caught, so its length is then that time."""
    rows = table[table.role == "predator"].groupby(by, as_index=False).agg(
        caught=("prey_captured", "max"), total=("prey_total", "max"), steps=("steps", "max"))  # fmt: skip
    every = rows.caught == rows.total
    return rows.assign(captured=rows.caught / rows.total, time_to_capture=rows.steps.where(every))[[*by, "captured", "time_to_capture", "steps"]]


def episode_measures(task: str, table: pd.DataFrame, steps: int) -> pd.DataFrame:
    """One row per episode (per scenario) with the task's measures as columns."""
    if task == "predator_prey":
        table = chase_outcomes(table, ["scenario", "episode"])
        return table.assign(capture_rate=table.captured, time_to_capture=table.time_to_capture.fillna(steps))
    if task == "foraging":
        return table.assign(steps_to_all_food=table.steps_to_all_food.fillna(steps),
                            food_per_1000_steps=1000.0 * table.food_collected / table.steps)  # fmt: skip
    return table


def _summaries(task: str, table: pd.DataFrame, steps: int):
    """``(scenario, measure, the episodes' values, the statistic that summarises them, its name)``
    for each of the task's measures on each scenario of an evaluation table."""
    episodes = episode_measures(task, table, steps)
    for measure, (_, how) in MEASURES[task].items():
        statistic = np.median if how == "median" else np.mean
        for scenario, values in episodes.groupby("scenario")[measure]:
            yield scenario, measure, values.to_numpy(dtype=float), statistic, how


def task_scores(task: str, table: pd.DataFrame, steps: int) -> dict[tuple[str, str], float]:
    """The task's measures on each scenario of an evaluation table: ``{(scenario, measure): score}``."""
    return {(scenario, measure): float(statistic(values)) for scenario, measure, values, statistic, _ in _summaries(task, table, steps)}


def task_estimates(task: str, table: pd.DataFrame, steps: int) -> dict[tuple[str, str], Estimate]:
    """:func:`task_scores`, each with its 95 % percentile bootstrap interval over the episodes:
    ``{(scenario, measure): Estimate}``. A measure whose episodes differ a lot (a few with a
    robot looping in a corner, say) gets a wide one."""
    # Imported here: the analysis package brings matplotlib, which evaluation workers need not load.
    from marl_robobo.analysis.stats import bootstrap

    return {(scenario, measure): bootstrap(values, statistic=statistic, name=how)
            for scenario, measure, values, statistic, how in _summaries(task, table, steps)}  # fmt: skip


def check_table_epsilon(task: str, epsilon: float) -> float:
    """``epsilon``, or a ValueError where it is no probability or the task is the chase, whose
    tables are evaluated greedily."""
    if check_epsilon(epsilon) and task == "predator_prey":
        raise ValueError(f"predator-prey tables are evaluated greedily: an epsilon ({epsilon:g}) is for a single-robot task")
    return epsilon


def evaluate_tables(task: str, tables: dict, scenarios, episodes: int, steps: int, seed: int, env_options: dict,
                    epsilon: float = 0.0) -> pd.DataFrame:  # fmt: skip
    """Greedy evaluation of a run's tables (by agent, see :func:`~marl_robobo.experiments.runs.load_tables`)
    on every scenario, one row per episode (and agent); with ``epsilon``, a single-robot table
    dithers (a uniformly random action at that share of the steps, see
    :class:`~marl_robobo.experiments.policies.TablePolicy`)."""
    check_table_epsilon(task, epsilon)
    frames = []
    for scenario in scenarios:
        if task == "predator_prey":
            frames.append(evaluate_chase(tables, scenario, episodes, steps, seed, env_options))
        else:
            frames.append(evaluate(TablePolicy(tables[SINGLE], epsilon), task, scenario, episodes, steps, seed, env_options))
    return pd.concat(frames, ignore_index=True)
