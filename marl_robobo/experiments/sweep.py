"""Sweeps: a grid (or random draws from it) of settings of a protocol, crossed with seeds.

A setting names any field of a protocol by its path (``learning.alpha``, ``refine.rounds``,
``evaluation.episodes``, ``stages.epsilon.start`` for every stage) or any environment option
(``env.ir_threshold``); a bare name (``alpha``) stands for the one path that ends in it. Each
(setting, seed) is an ordinary run folder, ``OUT/runs/<protocol>__<setting>__seed<N>``, so it
resumes, and a sweep run again skips what is finished (its evaluation is kept beside it). Each
run is seeded by its own seed alone, so the table is the same on any backend and worker count.

The result is ``OUT/sweep.csv``, one row per run: the settings as columns, the seed, the
task's evaluation measures (see :mod:`~marl_robobo.experiments.measures`) on each evaluation
map and their mean over maps, and ``status`` and ``error`` for a run that failed. A table is
scored as its protocol's evaluation runs it: greedily, or dithering at ``evaluation.epsilon``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

from marl_robobo.envs.options import env_option_types
from marl_robobo.experiments.engine import Failure, run_jobs
from marl_robobo.experiments.measures import MEASURES, evaluate_tables, task_scores
from marl_robobo.experiments.protocols import Protocol, check_protocol
from marl_robobo.experiments.runs import jsonable, load_tables, run_dir_name
from marl_robobo.experiments.training import train
from marl_robobo.sim.scenario import parse_record

_RECORDS = ("learning", "refine", "cotraining", "evaluation", "randomization")


def parse_values(text: str) -> list:
    """``"0.05,0.1,true,front"`` -> ``[0.05, 0.1, True, "front"]``: numbers, booleans, strings."""
    values = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            raise ValueError(f"an empty value in {text!r}")
        lowered = item.lower()
        if lowered in ("true", "false"):
            values.append(lowered == "true")
            continue
        try:
            values.append(int(item))
        except ValueError:
            try:
                values.append(float(item))
            except ValueError:
                values.append(item)
    return values


def parse_seeds(text: str) -> list[int]:
    """``"0-19"``, ``"0,3,5"`` or ``"0-4,10"`` -> seeds."""
    seeds: list[int] = []
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise ValueError(f"expected seeds as 0-19, 0,3,5 or 0-4,10; got {text!r}")
        low, high = int(match[1]), int(match[2] or match[1])
        if high < low:
            raise ValueError(f"a seed range runs upwards: {part.strip()!r}")
        seeds.extend(range(low, high + 1))
    return list(dict.fromkeys(seeds))


def _paths(protocol: Protocol) -> list[str]:
    """Every path a setting can name."""
    paths = []
    for record in _RECORDS:
        paths += [f"{record}.{f.name}" for f in dataclasses.fields(getattr(protocol, record))]
    stage = protocol.stages[0]
    paths += [f"stages.{f.name}" for f in dataclasses.fields(stage) if f.name not in ("epsilon", "scenario")]
    paths += [f"stages.epsilon.{f.name}" for f in dataclasses.fields(stage.epsilon)]
    not_swept = {"render_size", "observation", "reality", "reality_ranges"}  # display, and [randomization]'s
    paths += [f"env.{name}" for name in env_option_types(protocol.task) if name not in not_swept]
    return paths


def resolve_key(protocol: Protocol, key: str) -> str:
    """The full path a setting's key names (see the module docstring)."""
    paths = _paths(protocol)
    if key in paths:
        return key
    matches = [p for p in paths if p.endswith("." + key)]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise KeyError(f"{key!r} is ambiguous: say one of {', '.join(matches)}")
    raise KeyError(f"no protocol field or env option {key!r}; settable are {', '.join(paths)}")


def apply_settings(protocol: Protocol, setting: dict) -> Protocol:
    """The protocol with each ``path: value`` set, validated as a protocol file is."""
    table = jsonable(dataclasses.asdict(protocol))
    table.pop("source")
    for path, value in setting.items():
        head, *rest = path.split(".")
        if head == "stages":
            for stage in table["stages"]:
                target = stage
                for part in rest[:-1]:
                    target = target[part]
                target[rest[-1]] = value
        elif head == "env":
            table["env"][rest[0]] = value
        else:
            table[head][rest[0]] = value
    source = "--set " + ", ".join(f"{k}={v}" for k, v in setting.items())
    return dataclasses.replace(parse_record(Protocol, table, source), source=source)


def settings_grid(axes: dict[str, list], random: int | None = None, seed: int = 0) -> list[dict]:
    """Every combination of the axes' values, or ``random`` of them drawn without replacement."""
    grid = [dict(zip(axes, values)) for values in itertools.product(*axes.values())]
    if random is not None and random < len(grid):
        picked = np.random.default_rng(seed).choice(len(grid), size=random, replace=False)
        grid = [grid[i] for i in sorted(picked)]
    return grid


def setting_slug(setting: dict) -> str:
    """A folder-safe name of a setting: ``alpha-0.05_ir_threshold-8``."""
    text = "_".join(f"{k.split('.')[-1]}-{v}" for k, v in setting.items())
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text)


def _job(protocol: Protocol, setting: dict, seed: int, out: str, epochs, steps, scenarios, episodes) -> dict:
    """Train one (setting, seed) (or resume it) and evaluate its tables as the protocol's
    evaluation runs them: greedily, or dithering at its ``epsilon``."""
    spec = apply_settings(protocol, setting)
    if epochs or steps:
        spec = spec.scaled(epochs, steps)
    run_dir = Path(out) / "runs" / run_dir_name(spec, seed, setting_slug(setting))
    train(spec, seed, run_dir, progress=False)
    ev = spec.evaluation
    scenarios = list(scenarios or ev.maps() or dict.fromkeys(s.scenario for s in spec.stages))
    evaluation = {"scenarios": scenarios, "episodes": episodes or ev.episodes, "steps": steps or ev.steps, "seed": 1000 + seed}
    if ev.epsilon:  # a greedy evaluation's record stays as it was, so its kept scores still count
        evaluation["epsilon"] = ev.epsilon
    cache = run_dir / "sweep_evaluation.json"
    if cache.is_file() and json.loads(cache.read_text())["evaluation"] == evaluation:
        scores = json.loads(cache.read_text())["scores"]
    else:
        table = evaluate_tables(spec.task, load_tables(run_dir), scenarios, evaluation["episodes"], evaluation["steps"],
                                evaluation["seed"], dict(spec.env), ev.epsilon)  # fmt: skip
        scores = {f"{measure}@{scenario}": value for (scenario, measure), value in task_scores(spec.task, table, evaluation["steps"]).items()}
        cache.write_text(json.dumps({"evaluation": evaluation, "scores": scores}, indent=1) + "\n")
    for measure in MEASURES[spec.task]:
        scores[measure] = float(np.mean([v for k, v in scores.items() if k.startswith(measure + "@")]))
    return {"run": str(run_dir), **scores}


def sweep(
    protocol: Protocol, axes: dict[str, list], seeds: list[int], out: str | Path, random: int | None = None,
    epochs: int | None = None, steps: int | None = None, evaluate: list[str] | None = None, episodes: int | None = None,
    workers: int | None = None, backend: str = "local", address: str | None = None, progress: bool = True,
) -> pd.DataFrame:  # fmt: skip
    """Run the sweep (see the module docstring) and write ``OUT/sweep.csv``; returns its table."""
    axes = {resolve_key(protocol, key): values for key, values in axes.items()}
    grid = settings_grid(axes, random)
    for setting in grid:  # a bad value fails here, before any run
        check_protocol(apply_settings(protocol, setting))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(protocol, setting, seed, str(out), epochs, steps, evaluate, episodes) for setting in grid for seed in seeds]
    results = run_jobs(_job, jobs, workers, backend, address, progress, desc=f"sweep {protocol.name}", catch=True)
    rows = []
    for (_, setting, seed, *_), result in zip(jobs, results):
        row = {**setting, "seed": seed}
        if isinstance(result, Failure):
            row.update(status="failed", error=result.error)
        else:
            row.update(status="ok", error="", **result)
        rows.append(row)
    table = pd.DataFrame(rows)
    table.to_csv(out / "sweep.csv", index=False)
    return table


def summary(table: pd.DataFrame, axes: list[str], measures: list[str]) -> pd.DataFrame:
    """Mean and 95 % interval half-width (1.96 standard errors) of each measure over the seeds
    of each setting; failed runs are counted, not averaged."""
    ok = table[table.status == "ok"]
    grouped = ok.groupby(axes)[measures]
    means, sems = grouped.mean(), grouped.sem()
    result = pd.concat({"mean": means, "ci95": 1.96 * sems}, axis=1)
    result[("runs", "ok")] = grouped.size()
    result[("runs", "failed")] = table[table.status != "ok"].groupby(axes).size().reindex(result.index).fillna(0).astype(int)
    return result.round(4)


def measures_of(table: pd.DataFrame) -> list[str]:
    """The mean-over-maps measure columns of a sweep table."""
    return [c for task in MEASURES.values() for c in task if c in table]
