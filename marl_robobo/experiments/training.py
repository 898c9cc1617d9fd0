"""The training driver: a protocol run for one seed into a run folder, epoch by epoch.

Every completed epoch is checkpointed (the table, the metrics so far), so an interrupted run
resumes from its last completed epoch and ends exactly as an uninterrupted one would: every
epoch's random streams are made from the run's seed and the epoch's number. The epochs
themselves are run by :mod:`~marl_robobo.experiments.single_agent` and
:mod:`~marl_robobo.experiments.chase`; a protocol with an active ``[refine]`` table then goes
through :mod:`~marl_robobo.experiments.refinement`.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from marl_robobo.experiments.chase import learning_sides, run_chase_epoch
from marl_robobo.experiments.protocols import Protocol, make_env, refined_agent
from marl_robobo.experiments.refinement import ChaseScorer, PolicyScorer, RefineSpec, mirror_pair_indices, polish, refine, symmetrize
from marl_robobo.experiments.runs import SINGLE, RunDirectory, epoch_seed, jsonable, load_tables, locked, open_run, table_file
from marl_robobo.experiments.single_agent import run_epoch
from marl_robobo.learning import QLearningAgent, QTable, SarsaAgent
from marl_robobo.learning.qtable import write_json_atomic, write_text_atomic


def make_agent(protocol: Protocol, task: str, states, actions, table: QTable | None = None) -> QLearningAgent:
    """The protocol's learner over a table with these labels: the given one, checked, or zeros."""
    actions = tuple(actions)
    if table is None:
        table = QTable(task, states, actions)
    else:
        table.check_fits(task, states, actions)
    spec = protocol.learning
    if spec.algorithm == "sarsa":
        return SarsaAgent(table, spec.alpha, spec.gamma, spec.update_rule, trace_decay=spec.trace_decay)
    return QLearningAgent(table, spec.alpha, spec.gamma, spec.update_rule)


def table_metadata(protocol: Protocol, seed: int, epochs: int, env, agent: str = SINGLE) -> dict:
    """What a saved table says of its training. The env options travel with it, since evaluating
    it elsewhere needs the same world; the randomization it trained under, where it had one;
    and each action's wheel commands and the perception settings, for a script on a robot."""
    controller = env.controller_record() if agent == SINGLE else env.controller_record(agent)
    metadata = {"protocol": protocol.name, "seed": seed, "epochs": epochs, "env": dict(protocol.env), "controller": controller}
    if protocol.randomization.active:
        metadata["randomization"] = jsonable(dataclasses.asdict(protocol.randomization))
    return metadata


def make_learners(protocol: Protocol, env, tables: dict[str, QTable]) -> dict[str, QLearningAgent]:
    """One agent per learning robot, each owning its own table (given, or new and zero)."""
    actions = [a.name for a in env.task.actions]
    if protocol.task != "predator_prey":
        return {SINGLE: make_agent(protocol, env.task.name, env.task.states, actions, tables.get(SINGLE))}
    return {
        name: make_agent(protocol, *env.agent_table_labels(name), actions, tables.get(name))
        for name in env.possible_agents
    }


def train(
    protocol: Protocol,
    seed: int,
    out_dir: str | Path,
    resume: bool = True,
    progress: bool = True,
    stop_after: int | None = None,
    label: str | None = None,
) -> pd.DataFrame:
    """Run a protocol for one seed into ``out_dir``; returns the per-epoch metrics.

    With ``resume`` and a checkpoint of the same configuration in ``out_dir``, the completed
    epochs are kept and training goes on from the next one, to the same end, bit for bit, as a
    run never interrupted; without it the folder is emptied first. ``stop_after`` ends the run
    after that many epochs in all (as an interruption would), leaving it resumable. ``label``
    names the progress bar. A folder another process is writing is refused (:class:`RunLocked`).
    """
    check_seed(seed)
    run = RunDirectory(out_dir)
    with locked(run):
        if protocol.refine.active:
            return _train_refined(protocol, seed, run, resume, progress, stop_after)
        return _train(protocol, seed, run, resume, progress, stop_after, label)


def check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"a run's seed must be a whole number >= 0, got {seed!r}")
    return int(seed)


def _commit(run: RunDirectory, completed: int, tables: dict[str, QTable], rows: list[dict], snapshots: dict | None = None,
            **extra) -> None:  # fmt: skip
    """Epoch ``completed`` done: one atomic write of the checkpoint, which holds it all, then
    the tables, metrics and this epoch's snapshot as their own files (rewritten from the
    checkpoint on resume)."""
    tables_data = {n: t.to_dict() for n, t in tables.items()}
    snapshots = snapshots or {}
    checkpoint = {"completed_epochs": completed, "agents": list(tables), "tables": tables_data, "metrics": rows,
                  **({"snapshots": snapshots} if snapshots else {}), **extra}  # fmt: skip
    write_json_atomic(run.checkpoint, checkpoint)
    _write_files(run, tables, rows, {k: v for k, v in snapshots.items() if k == str(completed)})


def _snapshot_due(every: int, completed: int, total: int) -> bool:
    """Snapshots every ``every`` epochs, and always of the last one."""
    return bool(every) and (completed % every == 0 or completed == total)


def snapshot_dir(run_dir: str | Path, epoch: int) -> Path:
    """Where a run keeps the tables of both sides after ``epoch`` epochs."""
    return Path(run_dir) / "snapshots" / f"epoch{epoch:03d}"


def _write_files(run: RunDirectory, tables: dict[str, QTable], rows: list[dict], snapshots: dict | None = None) -> None:
    for name, table in tables.items():
        table.save(table_file(run, name))
    if rows:
        write_text_atomic(run.metrics, pd.DataFrame(rows).to_csv(index=False))
    for epoch, snapshot in (snapshots or {}).items():
        folder = snapshot_dir(run.path, int(epoch))
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in snapshot.items():
            QTable.from_dict(data, str(run.checkpoint)).save(folder / f"q_table_{name}.json")


def _restore(run: RunDirectory, checkpoint: dict) -> tuple[int, list[dict], dict[str, QTable]]:
    """The completed epochs, metrics rows and tables of a checkpoint, with the run's other files
    made to match it again (a kill may have come between the checkpoint and them)."""
    if "tables" not in checkpoint:  # written before checkpoints held the whole epoch
        done = checkpoint["completed_epochs"]
        rows = pd.read_csv(run.metrics).to_dict("records") if done else []
        return done, rows, load_tables(run.path)
    tables = {name: QTable.from_dict(data, str(run.checkpoint)) for name, data in checkpoint["tables"].items()}
    rows = list(checkpoint["metrics"])
    _write_files(run, tables, rows, checkpoint.get("snapshots", {}))
    return checkpoint["completed_epochs"], rows, tables


def _train(protocol: Protocol, seed: int, run: RunDirectory, resume: bool, progress: bool, stop_after: int | None,
           label: str | None) -> pd.DataFrame:  # fmt: skip
    from tqdm import tqdm

    config = {"protocol": jsonable(dataclasses.asdict(protocol)), "seed": seed}
    rows: list[dict] = []
    tables: dict[str, QTable] = {}
    done = 0
    checkpoint = open_run(run, config, resume)
    snapshots: dict[str, dict] = dict(checkpoint.get("snapshots", {})) if checkpoint else {}
    if checkpoint is not None:
        done, rows, tables = _restore(run, checkpoint)

    epochs = [(i, stage, k) for i, stage in enumerate(protocol.stages) for k in range(stage.epochs)]
    bar = tqdm(total=sum(stage.steps for _, stage, _ in epochs), initial=sum(stage.steps for _, stage, _ in epochs[:done]),
               desc=label or f"{protocol.name} seed {seed}", unit="step", disable=not progress, file=sys.stderr, leave=False)  # fmt: skip
    learners = None
    env, env_stage = None, None
    for epoch, (stage_index, stage, stage_epoch) in enumerate(epochs):
        if epoch < done:
            continue
        if stop_after is not None and epoch >= stop_after:
            break
        if env_stage != stage_index:
            env, env_stage = make_env(protocol, stage.scenario, stage.steps), stage_index
        if learners is None:
            learners = make_learners(protocol, env, tables)
        for k, learner in enumerate(learners.values()):
            learner.rng = np.random.default_rng(epoch_seed(seed, epoch, 1 + k))
        epsilon = stage.epsilon.schedule()(stage_epoch)
        common = {"task": protocol.task, "protocol": protocol.name, "seed": seed, "stage": stage_index,
                  "scenario": stage.scenario, "epoch": epoch, "stage_epoch": stage_epoch, "epsilon": epsilon,
                  "steps_budget": stage.steps}  # fmt: skip
        if protocol.task == "predator_prey":
            sides = learning_sides(protocol, epoch)
            for row in run_chase_epoch(env, learners, epsilon, epoch_seed(seed, epoch), sides):
                rows.append({**common, **row})
        else:
            rows.append({**common, **run_epoch(env, learners[SINGLE], epsilon, epoch_seed(seed, epoch)).row()})
        for name, learner in learners.items():
            learner.table.metadata.update(table_metadata(protocol, seed, epoch + 1, env, name))
        if _snapshot_due(protocol.cotraining.snapshot_every, epoch + 1, len(epochs)):
            # A deep copy: the tables' metadata dicts go on changing with the training.
            snapshots[str(epoch + 1)] = copy.deepcopy({name: learner.table.to_dict() for name, learner in learners.items()})
        _commit(run, epoch + 1, {name: learner.table for name, learner in learners.items()}, rows, snapshots)
        bar.update(stage.steps)
    bar.close()
    return pd.DataFrame(rows)


def _scorer(protocol: Protocol, spec, seed: int, stream: int, first: int = 0) -> PolicyScorer:
    """The rollouts a :class:`RefineSpec` or its polish scores policies on: ``spec.starts``
    start poses drawn from ``seed``'s ``stream`` (from its ``first``), on ``spec.scenarios`` or
    else every stage's."""
    scenarios = list(spec.scenarios) or list(dict.fromkeys(stage.scenario for stage in protocol.stages))
    envs = [make_env(protocol, name, spec.steps) for name in scenarios]
    starts = [epoch_seed(seed, first + j, stream) for j in range(spec.starts)]
    if protocol.task == "predator_prey":
        return ChaseScorer(envs, starts, spec.steps, spec.crash_cost, spec.epsilon)
    return PolicyScorer(envs, starts, spec.steps, spec.crash_cost, spec.foraging_measure, spec.epsilon)


def _confirmation(protocol: Protocol, spec, seed: int, stream: int) -> PolicyScorer | None:
    """The rollouts that confirm a climb's changes: ``spec.confirm`` start poses of their own
    (none without)."""
    return _scorer(protocol, dataclasses.replace(spec, starts=spec.confirm), seed, stream) if spec.confirm else None


def _fresh(protocol: Protocol, spec, seed: int, stream: int):
    """With ``spec.fresh_starts``, round r's rollouts: the next ``spec.starts`` start poses of
    the climb's ``stream`` after the r rounds' before (none without)."""
    return functools.cache(lambda r: _scorer(protocol, spec, seed, stream, r * spec.starts)) if spec.fresh_starts else None


def _train_refined(protocol: Protocol, seed: int, run: RunDirectory, resume: bool, progress: bool, stop_after: int | None) -> pd.DataFrame:
    """Every restart's Q-learning run, then rollout refinement (see :mod:`marl_robobo.experiments.refinement`);
    returns every restart's per-epoch metrics, ``restart`` naming the restart. The refinement
    keeps its progress in ``refine_state.json`` after every restart it climbs from."""
    from tqdm import tqdm

    checkpoint = open_run(run, {"protocol": jsonable(dataclasses.asdict(protocol)), "seed": seed}, resume)
    if checkpoint is not None and checkpoint.get("refined"):
        _restore(run, checkpoint)
        return pd.read_csv(run.metrics)
    spec, plain = protocol.refine, dataclasses.replace(protocol, refine=RefineSpec())
    agent = refined_agent(protocol)
    frames, tables = [], []
    for k in range(spec.restarts):
        left = None if stop_after is None else stop_after - k * protocol.total_epochs
        if left is not None and left <= 0:
            break
        restart_dir = RunDirectory(run.path / f"restart{k}")
        restart_seed = seed if k == 0 else epoch_seed(seed, k, 90)
        with locked(restart_dir):
            metrics = _train(plain, restart_seed, restart_dir, resume, progress, left, f"{protocol.name} seed {seed} restart {k}")
        frames.append(metrics.assign(seed=seed, restart=k))
        if len(metrics) < protocol.total_epochs:
            break
        tables.append(load_tables(restart_dir.path)[agent])
    if not frames:
        return pd.DataFrame()
    metrics = pd.concat(frames, ignore_index=True)
    if len(tables) < spec.restarts:  # interrupted: resuming goes on from here
        write_text_atomic(run.metrics, metrics.to_csv(index=False))
        return metrics
    scorer = _scorer(protocol, spec, seed, 91)
    bar = tqdm(total=spec.restarts, desc=f"{protocol.name} seed {seed} refining", unit="restart", disable=not progress,
               file=sys.stderr, leave=False)  # fmt: skip
    table, comparisons = refine(tables, scorer, spec.rounds, spec.target, bar, run.path / "refine_state.json", spec.mirror,
                                _confirmation(protocol, spec, seed, 93), _fresh(protocol, spec, seed, 91))  # fmt: skip
    bar.close()
    if spec.polish.rounds:  # not kept part-way: an interrupted polish climbs again on resuming
        bar = tqdm(total=spec.polish.rounds * len(table.states), desc=f"{protocol.name} seed {seed} polishing", unit="state",
                   disable=not progress, file=sys.stderr, leave=False)  # fmt: skip
        table, polished = polish(table, _scorer(protocol, spec.polish, seed, 92), spec.polish.rounds, bar, spec.polish.mirror,
                                 _confirmation(protocol, spec.polish, seed, 94), _fresh(protocol, spec.polish, seed, 92))  # fmt: skip
        bar.close()
        comparisons = pd.concat([comparisons, polished], ignore_index=True)
    if spec.polish.symmetrize:  # after the polish, on start poses (and maps) of its own
        bar = tqdm(total=len(mirror_pair_indices(table.states)), desc=f"{protocol.name} seed {seed} checking symmetry", unit="pair",
                   disable=not progress, file=sys.stderr, leave=False)  # fmt: skip
        table, checked = symmetrize(table, _scorer(protocol, dataclasses.replace(spec.polish, starts=spec.polish.symmetrize), seed, 95), bar)
        bar.close()
        comparisons = pd.concat([comparisons, checked], ignore_index=True)
    table.metadata.update(table_metadata(protocol, seed, protocol.total_epochs, scorer.envs[0], agent))
    write_text_atomic(run.path / "refine.csv", comparisons.to_csv(index=False))
    _commit(run, protocol.total_epochs, {agent: table}, metrics.to_dict("records"), refined=True)
    (run.path / "refine_state.json").unlink(missing_ok=True)
    return metrics
