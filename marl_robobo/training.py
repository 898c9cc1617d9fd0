"""Training protocols (data in ``scenarios/protocols/``) and the one loop that runs them.

A protocol is a list of stages, each a scenario trained for some epochs of some steps with an
epsilon schedule that starts again at the stage's first epoch; one Q-table is carried through
all stages. Every completed epoch is checkpointed (the table, the metrics so far), so an
interrupted run resumes from its last completed epoch and ends exactly as an uninterrupted one
would: every epoch's random streams are made from the run's seed and the epoch's number.

A run directory holds ``config.json`` (protocol, seed, overrides), ``metrics.csv`` (one row per
epoch, and per agent in predator-prey), the latest tables (``q_table.json``, or one
``q_table_<agent>.json`` per learning robot in predator-prey) and ``checkpoint.json``. A
protocol with an active ``[refine]`` table (see :mod:`marl_robobo.refine`) trains each restart
into ``restart<k>/`` and writes the refined table, every restart's metrics and ``refine.csv``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from marl_robobo.envs.single_agent import ForagingEnv, ObstacleAvoidanceEnv, RoboboTaskEnv
from marl_robobo.learning import QLearningAgent, QTable, SarsaAgent
from marl_robobo.learning.qtable import write_json_atomic, write_text_atomic
from marl_robobo.learning.schedules import make_schedule
from marl_robobo.multi import run_chase_epoch
from marl_robobo.refine import PolicyScorer, RefineSpec, refine
from marl_robobo.sim.scenario import ScenarioError, builtin_dir, parse_record, read_toml
from marl_robobo.tasks.metrics import EpochMetrics

ENVS = {"obstacle_avoidance": ObstacleAvoidanceEnv, "foraging": ForagingEnv}


@dataclass(frozen=True)
class EpsilonSpec:
    kind: Literal["linear", "exponential", "constant"] = "linear"
    start: float = 1.0
    end: float = 0.1
    step: float = 0.1  # linear: drop per epoch
    decay: float = 0.8  # exponential: factor per epoch

    def schedule(self):
        if self.kind == "linear":
            return make_schedule("linear", start=self.start, end=self.end, step=self.step)
        if self.kind == "exponential":
            return make_schedule("exponential", start=self.start, end=self.end, decay=self.decay)
        return make_schedule("constant", value=self.start)


@dataclass(frozen=True)
class StageSpec:
    scenario: str
    epochs: int = field(metadata={"min": 0, "strict": True})
    steps: int = field(metadata={"min": 0, "strict": True})
    epsilon: EpsilonSpec = EpsilonSpec()


@dataclass(frozen=True)
class LearningSpec:
    algorithm: Literal["q_learning", "sarsa"] = "q_learning"
    alpha: float = 0.1
    gamma: float = 0.9
    update_rule: Literal["standard", "paper_literal"] = "standard"


@dataclass(frozen=True)
class EvaluationSpec:
    scenarios: tuple[str, ...] = ()
    episodes: int = field(default=3, metadata={"min": 0, "strict": True})
    steps: int = field(default=1000, metadata={"min": 0, "strict": True})


@dataclass(frozen=True)
class CoTrainingSpec:
    """Who learns when predator and prey both learn: all at once, or one side at a time
    for ``period`` epochs while the other side's policy stays frozen (greedy, no updates)."""

    schedule: Literal["simultaneous", "alternating"] = "simultaneous"
    period: int = field(default=1, metadata={"min": 0, "strict": True})
    first: Literal["predator", "prey"] = "predator"


@dataclass(frozen=True)
class Protocol:
    name: str
    task: Literal["obstacle_avoidance", "foraging", "predator_prey"]
    stages: tuple[StageSpec, ...]
    description: str = ""
    learning: LearningSpec = LearningSpec()
    env: dict = field(default_factory=dict)  # options for the task's environment
    evaluation: EvaluationSpec = EvaluationSpec()
    cotraining: CoTrainingSpec = CoTrainingSpec()
    refine: RefineSpec = RefineSpec()
    source: str = field(default="<memory>", compare=False)

    @property
    def total_epochs(self) -> int:
        return sum(s.epochs for s in self.stages)

    def scaled(self, epochs: int | None = None, steps: int | None = None) -> "Protocol":
        """The same protocol with every stage cut to ``epochs`` epochs of ``steps`` steps (and
        the refinement's rollouts to ``steps`` steps)."""
        stages = tuple(
            dataclasses.replace(s, epochs=epochs or s.epochs, steps=steps or s.steps) for s in self.stages
        )
        refine = dataclasses.replace(self.refine, steps=steps or self.refine.steps)
        return dataclasses.replace(self, stages=stages, refine=refine)


def builtin_protocols() -> list[str]:
    """Names of the protocols shipped with the library."""
    return sorted(p.name[: -len(".toml")] for p in (builtin_dir() / "protocols").iterdir() if p.name.endswith(".toml"))


def load_protocol(name_or_path: str | Path) -> Protocol:
    """A built-in protocol by name (see ``scenarios/protocols/``) or a protocol file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        candidate = builtin_dir() / "protocols" / f"{name_or_path}.toml"
        if not candidate.is_file():
            known = ", ".join(builtin_protocols())
            raise KeyError(f"no built-in protocol named {str(name_or_path)!r}; choose one of {known}")
        text, source = candidate.read_text(), f"protocols/{name_or_path}.toml"
    else:
        text, source = path.read_text(), str(path)
    protocol = dataclasses.replace(parse_record(Protocol, read_toml(text, source), source), source=source)
    if not protocol.stages:
        raise ScenarioError(source, "stages", "at least one stage")
    if protocol.refine.active and protocol.task == "predator_prey":
        raise ScenarioError(source, "refine", "no [refine] table: rollout refinement is for the single-robot tasks")
    return protocol


def make_env(protocol: Protocol, scenario: str, max_steps: int, **kwargs):
    if protocol.task == "predator_prey":
        from marl_robobo.envs.predator_prey_v0 import parallel_env

        return parallel_env(scenario=scenario, max_steps=max_steps, **protocol.env, **kwargs)
    return ENVS[protocol.task](scenario=scenario, max_steps=max_steps, **protocol.env, **kwargs)


def make_agent(protocol: Protocol, task: str, states, actions, table: QTable | None = None) -> QLearningAgent:
    """The protocol's learner over a table with these labels: the given one, checked, or zeros."""
    actions = tuple(actions)
    if table is None:
        table = QTable(task, states, actions)
    else:
        table.check_fits(task, states, actions)
    spec = protocol.learning
    cls = SarsaAgent if spec.algorithm == "sarsa" else QLearningAgent
    return cls(table, spec.alpha, spec.gamma, spec.update_rule)


def epoch_seed(seed: int, epoch: int, stream: int = 0) -> int:
    """A seed for one random stream of one epoch, made from the run's seed."""
    return int(np.random.SeedSequence([seed, epoch, stream]).generate_state(1)[0])


def run_epoch(env: RoboboTaskEnv, agent: QLearningAgent, epsilon: float, seed: int, learn: bool = True) -> EpochMetrics:
    """One epoch (an episode of up to the env's max_steps): act, learn, and count."""
    metrics = EpochMetrics()
    state, _ = env.reset(seed=seed)
    action = agent.act(state, epsilon)
    while True:
        next_state, reward, terminated, truncated, info = env.step(action)
        next_action = agent.act(next_state, epsilon)
        if learn:
            agent.update(state, action, reward, next_state, terminated, next_action)
        metrics.add(reward, info, env.coverage.share)
        if terminated or truncated:
            return metrics
        state, action = next_state, next_action


def run_dir_name(protocol: Protocol, seed: int) -> str:
    """The folder name of one run: ``<protocol>__seed<N>``, as the CLI and ``reproduce`` write it."""
    return f"{protocol.name}__seed{seed}"


class RunDirectory:
    """The files of one training run, written atomically after every epoch."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    config = property(lambda self: self.path / "config.json")
    metrics = property(lambda self: self.path / "metrics.csv")
    table = property(lambda self: self.path / "q_table.json")
    checkpoint = property(lambda self: self.path / "checkpoint.json")


def table_file(run: RunDirectory, agent: str) -> Path:
    """Where a run keeps an agent's table: ``q_table.json`` for the single-robot tasks."""
    return run.table if agent == SINGLE else run.path / f"q_table_{agent}.json"


SINGLE = "agent"  # the one learner of a single-robot task


def load_tables(run_dir: str | Path) -> dict[str, QTable]:
    """Every table of a run directory, by agent (``agent`` for a single-robot task)."""
    run = RunDirectory(run_dir)
    tables = {p.stem[len("q_table_"):]: QTable.load(p) for p in sorted(run.path.glob("q_table_*.json"))}
    if run.table.exists():
        tables[SINGLE] = QTable.load(run.table)
    return tables


def make_learners(protocol: Protocol, env, tables: dict[str, QTable]) -> dict[str, QLearningAgent]:
    """One agent per learning robot, each owning its own table (given, or new and zero)."""
    actions = [a.name for a in env.task.actions]
    if protocol.task != "predator_prey":
        return {SINGLE: make_agent(protocol, env.task.name, env.task.states, actions, tables.get(SINGLE))}
    return {
        name: make_agent(protocol, *env.agent_table_labels(name), actions, tables.get(name))
        for name in env.possible_agents
    }


def learning_sides(protocol: Protocol, epoch: int) -> set[str]:
    """The roles whose agents learn in an epoch of a co-training schedule."""
    co = protocol.cotraining
    if co.schedule == "simultaneous":
        return {"predator", "prey"}
    first, second = co.first, "prey" if co.first == "predator" else "predator"
    return {first if (epoch // co.period) % 2 == 0 else second}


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
    epochs are kept and training goes on from the next one. ``stop_after`` ends the run after
    that many epochs in all (as an interruption would), leaving it resumable. ``label`` names
    the progress bar.
    """
    from tqdm import tqdm

    if protocol.refine.active:
        return _train_refined(protocol, seed, out_dir, resume, progress, stop_after)
    run = RunDirectory(out_dir)
    config = {"protocol": _jsonable(dataclasses.asdict(protocol)), "seed": seed}
    rows: list[dict] = []
    tables: dict[str, QTable] = {}
    done = 0
    checkpoint = _open_run(run, config, resume)
    if checkpoint is not None:
        done = checkpoint["completed_epochs"]
        rows = pd.read_csv(run.metrics).to_dict("records") if done else []
        tables = load_tables(run.path)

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
            # The env options travel with the table: evaluating it elsewhere needs the same world.
            learner.table.metadata.update(protocol=protocol.name, seed=seed, epochs=epoch + 1, env=dict(protocol.env))
            learner.table.save(table_file(run, name))
        write_text_atomic(run.metrics, pd.DataFrame(rows).to_csv(index=False))
        write_json_atomic(run.checkpoint, {"completed_epochs": epoch + 1, "agents": list(learners)})
        bar.update(stage.steps)
    bar.close()
    return pd.DataFrame(rows)


def _open_run(run: RunDirectory, config: dict, resume: bool) -> dict | None:
    """The checkpoint of a resumable run of this configuration in ``run``; or, starting
    afresh, None, with the directory made and the configuration written."""
    if resume and run.checkpoint.exists():
        if json.loads(run.config.read_text()) != config:
            raise ValueError(f"{run.path} holds a run of another configuration; use another directory or resume=False")
        return json.loads(run.checkpoint.read_text())
    run.path.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run.config, config)
    return None


def _train_refined(protocol: Protocol, seed: int, out_dir, resume: bool, progress: bool, stop_after: int | None) -> pd.DataFrame:
    """Every restart's Q-learning run, then rollout refinement (see :mod:`marl_robobo.refine`);
    returns every restart's per-epoch metrics, ``restart`` naming the restart."""
    from tqdm import tqdm

    run = RunDirectory(out_dir)
    checkpoint = _open_run(run, {"protocol": _jsonable(dataclasses.asdict(protocol)), "seed": seed}, resume)
    if checkpoint is not None and checkpoint.get("refined"):
        return pd.read_csv(run.metrics)
    spec, plain = protocol.refine, dataclasses.replace(protocol, refine=RefineSpec())
    frames, tables = [], []
    for k in range(spec.restarts):
        left = None if stop_after is None else stop_after - k * protocol.total_epochs
        if left is not None and left <= 0:
            break
        restart_dir = run.path / f"restart{k}"
        restart_seed = seed if k == 0 else epoch_seed(seed, k, 90)
        metrics = train(plain, restart_seed, restart_dir, resume, progress, left, f"{protocol.name} seed {seed} restart {k}")
        frames.append(metrics.assign(seed=seed, restart=k))
        if len(metrics) < protocol.total_epochs:
            break
        tables.append(load_tables(restart_dir)[SINGLE])
    if not frames:
        return pd.DataFrame()
    metrics = pd.concat(frames, ignore_index=True)
    write_text_atomic(run.metrics, metrics.to_csv(index=False))
    if len(tables) < spec.restarts:  # interrupted: resuming goes on from here
        return metrics
    scenarios = list(dict.fromkeys(stage.scenario for stage in protocol.stages))
    scorer = PolicyScorer([make_env(protocol, name, spec.steps) for name in scenarios],
                          [epoch_seed(seed, j, 91) for j in range(spec.starts)], spec.steps, spec.crash_cost)  # fmt: skip
    bar = tqdm(total=spec.restarts, desc=f"{protocol.name} seed {seed} refining", unit="restart", disable=not progress,
               file=sys.stderr, leave=False)  # fmt: skip
    table, comparisons = refine(tables, scorer, spec.rounds, spec.target, bar)
    bar.close()
    table.metadata.update(protocol=protocol.name, seed=seed, epochs=protocol.total_epochs, env=dict(protocol.env))
    table.save(run.table)
    write_text_atomic(run.path / "refine.csv", comparisons.to_csv(index=False))
    write_json_atomic(run.checkpoint, {"completed_epochs": protocol.total_epochs, "agents": [SINGLE], "refined": True})
    return metrics


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
