"""Transfer scores: how much of a table's nominal performance survives a reality profile.

Each run's greedy table is evaluated nominally and under each profile, with the same episode
seeds, on its protocol's evaluation scenarios, and scored on its task's own measures:

| task | measure | better | over episodes |
|---|---|---|---|
| obstacle avoidance | ``crashes_per_1000_steps`` | lower | mean |
| obstacle avoidance | ``coverage`` (share of free cells) | higher | mean |
| foraging | ``steps_to_all_food`` | lower | median; an episode that leaves food counts its whole budget |
| foraging | ``food_per_1000_steps`` | higher | mean |
| predator-prey | ``capture_rate`` (episodes with a capture) | higher | mean |
| predator-prey | ``time_to_capture`` (steps) | lower | median; an episode without a capture counts its budget |

The retained share is perturbed / nominal for a measure where higher is better and nominal /
perturbed where lower is better (1 where both are 0). Across runs, the Spearman rank correlation
of nominal and perturbed scores (the sim-vs-real correlation of Kadian et al. 2020) says whether
the tables that score better in simulation also score better on the "real" side. Each profile's
``position`` says where it lies against the run's training randomization: ``centre``,
``inside`` or ``outside`` (see :meth:`~marl_robobo.sim.reality.RealityRanges.position`).
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from marl_robobo.experiments.evaluation import evaluate, evaluate_chase
from marl_robobo.experiments.policies import TablePolicy
from marl_robobo.experiments.runs import SINGLE, RunDirectory, load_tables
from marl_robobo.sim.reality import RealityRanges, load_reality

#: measure -> (column of the evaluation, better, how episodes are summarised), per task.
MEASURES: dict[str, dict[str, tuple[str, str]]] = {
    "obstacle_avoidance": {"crashes_per_1000_steps": ("lower", "mean"), "coverage": ("higher", "mean")},
    "foraging": {"steps_to_all_food": ("lower", "median"), "food_per_1000_steps": ("higher", "mean")},
    "predator_prey": {"capture_rate": ("higher", "mean"), "time_to_capture": ("lower", "median")},
}


def episode_measures(task: str, table: pd.DataFrame, steps: int) -> pd.DataFrame:
    """One row per episode (per scenario) with the task's measures as columns."""
    if task == "predator_prey":
        table = table[table.role == "predator"].groupby(["scenario", "episode"], as_index=False).agg(
            captured=("prey_captured", "max"), first=("steps_to_first_capture", "min"))  # fmt: skip
        return table.assign(capture_rate=(table.captured > 0).astype(float), time_to_capture=table["first"].fillna(steps))
    if task == "foraging":
        return table.assign(steps_to_all_food=table.steps_to_all_food.fillna(steps),
                            food_per_1000_steps=1000.0 * table.food_collected / table.steps)  # fmt: skip
    return table


def _score(task: str, table: pd.DataFrame, steps: int) -> dict[tuple[str, str], float]:
    episodes = episode_measures(task, table, steps)
    scores = {}
    for measure, (_, how) in MEASURES[task].items():
        for scenario, values in episodes.groupby("scenario")[measure]:
            scores[scenario, measure] = float(values.median() if how == "median" else values.mean())
    return scores


def retained(nominal: float, perturbed: float, better: str) -> float:
    """The share of nominal performance kept (see the module docstring)."""
    top, bottom = (perturbed, nominal) if better == "higher" else (nominal, perturbed)
    if bottom == 0:
        return 1.0 if top == 0 else np.inf
    return top / bottom


def run_info(run_dir: str | Path) -> dict:
    """What transfer needs of a finished run: its task, tables, evaluation settings and the
    randomization it trained under."""
    run = RunDirectory(run_dir)
    if not run.config.is_file():
        raise FileNotFoundError(f"{run.path}: not a run folder of `marl-robobo train` (no config.json)")
    config = json.loads(run.config.read_text())
    protocol = config["protocol"]
    tables = load_tables(run.path)
    if not tables:
        raise FileNotFoundError(f"{run.path}: no Q-table yet; is the run finished?")
    randomization = protocol.get("randomization") or {"profile": "nominal", "ranges": {}}
    return {
        "path": str(run.path), "protocol": protocol["name"], "task": protocol["task"], "seed": config["seed"],
        "tables": tables, "env": dict(protocol.get("env", {})), "scenarios": list(protocol["evaluation"]["scenarios"]),
        "steps": int(protocol["evaluation"]["steps"]), "randomization": randomization,
    }  # fmt: skip


def _evaluate(info: dict, profile: str, episodes: int, steps: int, seed: int) -> pd.DataFrame:
    options = {**info["env"], "reality": profile}
    frames = []
    for scenario in info["scenarios"]:
        if info["task"] == "predator_prey":
            frames.append(evaluate_chase(info["tables"], scenario, episodes, steps, seed, options))
        else:
            frames.append(evaluate(TablePolicy(info["tables"][SINGLE]), info["task"], scenario, episodes, steps, seed, options))
    return pd.concat(frames, ignore_index=True)


def transfer_run(run_dir: str | Path, profiles: list[str], episodes: int, steps: int | None = None, seed: int = 1000) -> pd.DataFrame:
    """The tidy transfer table of one run: one row per scenario, profile and measure."""
    info = run_info(run_dir)
    steps = steps or info["steps"]
    base = load_reality(info["randomization"]["profile"])
    ranges = RealityRanges.parse(info["randomization"]["ranges"], info["path"], "randomization.ranges")
    nominal = _score(info["task"], _evaluate(info, "nominal", episodes, steps, seed), steps)
    rows = []
    for name in profiles:
        profile = load_reality(name)
        position = ranges.position(base, profile)
        perturbed = _score(info["task"], _evaluate(info, name, episodes, steps, seed), steps)
        for (scenario, measure), value in nominal.items():
            better = MEASURES[info["task"]][measure][0]
            rows.append({
                "run": info["path"], "protocol": info["protocol"], "task": info["task"], "seed": info["seed"],
                "scenario": scenario, "profile": profile.name, "position": position, "measure": measure, "better": better,
                "nominal": value, "perturbed": perturbed[scenario, measure],
                "retained": retained(value, perturbed[scenario, measure], better), "episodes": episodes,
            })  # fmt: skip
    return pd.DataFrame(rows)


def transfer(
    runs: list[str | Path], profiles: list[str], episodes: int = 20, steps: int | None = None, seed: int = 1000,
    workers: int | None = None, progress: bool = True,
) -> pd.DataFrame:  # fmt: skip
    """:func:`transfer_run` for every run, in parallel over ``workers`` processes."""
    from tqdm import tqdm

    for name in profiles:
        load_reality(name)  # a bad name fails before any work
    for run in runs:
        run_info(run)
    workers = min(workers or os.cpu_count() or 1, len(runs))
    with ProcessPoolExecutor(workers) as pool:
        futures = [pool.submit(transfer_run, run, profiles, episodes, steps, seed) for run in runs]
        frames = [f.result() for f in tqdm(futures, desc="transfer", unit="run", disable=not progress)]
    return pd.concat(frames, ignore_index=True)


def rank_correlations(table: pd.DataFrame) -> pd.DataFrame:
    """Spearman's rank correlation of nominal and perturbed scores across runs, per protocol
    group (the task), profile, scenario and measure; NaN with fewer than 3 runs or no spread."""
    rows = []
    for (task, profile, scenario, measure), group in table.groupby(["task", "profile", "scenario", "measure"]):
        rho = group.nominal.rank().corr(group.perturbed.rank()) if len(group) >= 3 else np.nan
        rows.append({"task": task, "profile": profile, "scenario": scenario, "measure": measure, "runs": len(group),
                     "spearman": rho})  # fmt: skip
    return pd.DataFrame(rows)


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Medians over runs of each protocol's nominal and perturbed scores and retained share."""
    return (
        table.groupby(["protocol", "profile", "scenario", "measure"])[["nominal", "perturbed", "retained"]]
        .median()
        .round(3)
    )
