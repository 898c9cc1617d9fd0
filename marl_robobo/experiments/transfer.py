"""Transfer scores: how much of a table's nominal performance survives a reality profile.

Each run's table is evaluated nominally and under each profile, with the same episode seeds,
on its protocol's evaluation scenarios, and scored on its task's own measures (see
:mod:`marl_robobo.experiments.measures`). It runs as its protocol's evaluation runs it: greedily,
or dithering at the evaluation's ``epsilon`` (a table polished to run that way), unless told
another epsilon.

The retained share is perturbed / nominal for a measure where higher is better and nominal /
perturbed where lower is better (1 where both are 0). Each score comes with its 95 % bootstrap
interval over the episodes (``nominal_low``, ``nominal_high``, ``perturbed_low``,
``perturbed_high``): whether a table stays under a bound is only as sure as that. Across runs,
the Spearman rank correlation of nominal and perturbed scores (the sim-vs-real correlation of
Kadian et al. 2020) says whether the tables that score better in simulation also score better
on the "real" side. Each profile's ``position`` says where it lies against the run's training
randomization: ``centre``, ``inside`` or ``outside`` (see
:meth:`~marl_robobo.sim.reality.RealityRanges.position`).

Given a folder to keep them in, each run's rows are written there as soon as the run is scored,
under a name made from the run's config, its tables, every setting of the scoring (the
profiles' values included) and the library's version and code: an interrupted transfer loses
only the runs being scored, and a rerun with the same settings takes the rows kept and scores
only the others.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from marl_robobo.experiments.engine import run_jobs
from marl_robobo.experiments.measures import (
    MEASURES,
    check_table_epsilon,
    evaluate_tables,
    task_estimates,
)
from marl_robobo.experiments.runs import RunDirectory, kept_path, kept_table, load_tables, run_digest, say_kept
from marl_robobo.sim import World, load_scenario
from marl_robobo.sim.mapgen import with_held_out
from marl_robobo.sim.reality import RealityRanges, load_reality

if TYPE_CHECKING:
    from marl_robobo.analysis.stats import Estimate


def retained(nominal: float, perturbed: float, better: str) -> float:
    """The share of nominal performance kept (see the module docstring)."""
    top, bottom = (perturbed, nominal) if better == "higher" else (nominal, perturbed)
    if bottom == 0:
        return 1.0 if top == 0 else np.inf
    return top / bottom


def evaluation_epsilon(protocol: dict) -> float:
    """The evaluation epsilon of a protocol as a run's config.json records it (0: greedy)."""
    return float(protocol.get("evaluation", {}).get("epsilon", 0.0))


def run_info(run_dir: str | Path) -> dict:
    """What transfer needs of a finished run: its task, tables, evaluation settings (its
    epsilon too) and the randomization it trained under."""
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
        "tables": tables, "env": dict(protocol.get("env", {})), "scenarios": with_held_out(protocol["evaluation"]["scenarios"], protocol["evaluation"].get("held_out_maps", 0)),
        "steps": int(protocol["evaluation"]["steps"]), "epsilon": evaluation_epsilon(protocol),
        "randomization": randomization,
    }  # fmt: skip


def run_epsilon(info: dict, epsilon: float | None) -> float:
    """The epsilon a run's table is scored at: ``epsilon``, or its protocol's evaluation one
    (see :func:`~marl_robobo.experiments.measures.check_table_epsilon`)."""
    try:
        return check_table_epsilon(info["task"], info["epsilon"] if epsilon is None else epsilon)
    except ValueError as err:
        raise ValueError(f"{info['path']}: {err}") from None


def _scores(info: dict, profile: str, episodes: int, steps: int, seed: int, epsilon: float) -> dict[tuple[str, str], Estimate]:
    options = {**info["env"], "reality": profile}
    evaluation = evaluate_tables(info["task"], info["tables"], info["scenarios"], episodes, steps, seed, options, epsilon)
    return task_estimates(info["task"], evaluation, steps)


def kept_file(info: dict, profiles: list[str], episodes: int, steps: int | None, seed: int, epsilon: float | None,
              keep: str | Path) -> Path:  # fmt: skip
    """Where :func:`transfer_run` keeps the rows of one run (its :func:`run_info`) in the folder
    ``keep``: a name from the run's folder, its config and tables' files, the settings it is
    scored with and the library's version and code."""
    run = Path(info["path"]).resolve()
    settings = {
        "run": str(run), "episodes": episodes, "steps": steps or info["steps"], "seed": seed,
        "epsilon": run_epsilon(info, epsilon), "profiles": [[p.name, p.values()] for p in map(load_reality, profiles)],
    }  # fmt: skip
    return kept_path(keep, run.name, [run_digest(run).hexdigest()], settings)


def transfer_run(run_dir: str | Path, profiles: list[str], episodes: int, steps: int | None = None, seed: int = 1000,
                 epsilon: float | None = None, keep: str | Path | None = None) -> pd.DataFrame:  # fmt: skip
    """The tidy transfer table of one run: one row per scenario, profile and measure, the
    table run at ``epsilon`` (left out, its protocol's evaluation epsilon: see :func:`run_epsilon`).
    With ``keep``, the rows kept there for the same run and settings, or, when there are none,
    the rows scored and then kept there (see :func:`kept_file`)."""
    info = run_info(run_dir)
    kept = kept_file(info, profiles, episodes, steps, seed, epsilon, keep) if keep is not None else None
    return kept_table(kept, lambda: _transfer_rows(info, profiles, episodes, steps or info["steps"], seed, run_epsilon(info, epsilon)))


def _transfer_rows(info: dict, profiles: list[str], episodes: int, steps: int, seed: int, epsilon: float) -> pd.DataFrame:
    base = load_reality(info["randomization"]["profile"])
    ranges = RealityRanges.parse(info["randomization"]["ranges"], info["path"], "randomization.ranges")
    nominal = _scores(info, "nominal", episodes, steps, seed, epsilon)
    rows = []
    for name in profiles:
        profile = load_reality(name)
        position = ranges.position(base, profile)
        perturbed = _scores(info, name, episodes, steps, seed, epsilon)
        for (scenario, measure), before in nominal.items():
            better, after = MEASURES[info["task"]][measure][0], perturbed[scenario, measure]
            rows.append({
                "run": info["path"], "protocol": info["protocol"], "task": info["task"], "seed": info["seed"],
                "scenario": scenario, "profile": profile.name, "position": position, "measure": measure, "better": better,
                "nominal": before.value, "nominal_low": before.low, "nominal_high": before.high,
                "perturbed": after.value, "perturbed_low": after.low, "perturbed_high": after.high,
                "retained": retained(before.value, after.value, better), "episodes": episodes, "epsilon": epsilon,
            })  # fmt: skip
    return pd.DataFrame(rows)


def transfer(
    runs: list[str | Path], profiles: list[str], episodes: int = 20, steps: int | None = None, seed: int = 1000,
    workers: int | None = None, progress: bool = True, epsilon: float | None = None, keep: str | Path | None = None,
    backend: str = "local", address: str | None = None,
) -> pd.DataFrame:  # fmt: skip
    """:func:`transfer_run` for every run, in parallel over ``workers`` processes (or on a
    cluster: ``backend`` and ``address`` as :func:`~marl_robobo.experiments.engine.run_jobs`
    takes them); with ``keep``, each run's rows kept in that folder as it is scored, and taken
    from it on a rerun (with ``progress``, how many are taken is said on stderr)."""
    realities = [load_reality(name) for name in profiles]  # a bad name fails before any work
    kept, fitted = 0, set()
    for run in runs:
        info = run_info(run)
        run_epsilon(info, epsilon)  # as does a folder that is no run, or a chase given an epsilon
        for scenario in sorted({str(name).split("#")[0] for name in info["scenarios"]} - fitted):  # as does a profile a map cannot run
            for reality in realities:
                World(load_scenario(scenario), reality=reality)  # a latency past the control step, say
            fitted.add(scenario)
        if keep is not None:
            kept += kept_file(info, profiles, episodes, steps, seed, epsilon, keep).is_file()
    if keep is not None:
        Path(keep).mkdir(parents=True, exist_ok=True)
        if progress:
            say_kept(kept, len(runs), "runs", "scored", keep)
    jobs = [(run, profiles, episodes, steps, seed, epsilon, keep) for run in runs]
    return pd.concat(run_jobs(transfer_run, jobs, workers, backend, address, progress=progress, desc="transfer"), ignore_index=True)


def spearman(nominal: pd.Series, perturbed: pd.Series) -> float:
    """Spearman's rank correlation of paired scores; NaN with fewer than 3 pairs, or where one
    side's scores are all equal (no ranking to compare)."""
    return float(nominal.rank().corr(perturbed.rank())) if len(nominal) >= 3 else float("nan")


def rank_correlations(table: pd.DataFrame) -> pd.DataFrame:
    """Spearman's rank correlation of nominal and perturbed scores across runs, per protocol
    group (the task), profile, scenario and measure; NaN with fewer than 3 runs or no spread."""
    rows = []
    for (task, profile, scenario, measure), group in table.groupby(["task", "profile", "scenario", "measure"]):
        rho = spearman(group.nominal, group.perturbed)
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


#: Crashes per 1000 steps that an obstacle-avoidance table stays at or under, on every map, to count as safe.
SAFE_CRASHES = 2.0


def safe_runs(table: pd.DataFrame, bound: float = SAFE_CRASHES) -> pd.DataFrame:
    """Per protocol and profile of obstacle-avoidance rows: how many runs crash at most
    ``bound`` times per 1000 steps on every map under the profile (``safe``) and nominally
    (``safe_nominally``), and the median over runs of the worst map's crash rate."""
    crashes = table[table.measure == "crashes_per_1000_steps"]
    worst = crashes.groupby(["protocol", "profile", "run"])[["nominal", "perturbed"]].max()
    by_profile, safe = worst.groupby(level=["protocol", "profile"]), (worst <= bound).groupby(level=["protocol", "profile"]).sum()
    return pd.DataFrame({"runs": by_profile.size(), "safe": safe.perturbed, "safe_nominally": safe.nominal,
                         "median_worst_map": by_profile.perturbed.median()})  # fmt: skip
