"""Run folders: where one training run keeps its files, and the seeds of its random streams.

A run directory holds ``config.json`` (protocol, seed, overrides), ``metrics.csv`` (one row per
epoch, and per agent in predator-prey), the latest tables (``q_table.json``, or one
``q_table_<agent>.json`` per learning robot in predator-prey) and ``checkpoint.json``. A
protocol with an active ``[refine]`` table trains each restart into ``restart<k>/`` and writes
the refined table, every restart's metrics and ``refine.csv``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from marl_robobo.learning import QTable
from marl_robobo.learning.qtable import write_json_atomic

if TYPE_CHECKING:
    from marl_robobo.experiments.protocols import Protocol


def epoch_seed(seed: int, epoch: int, stream: int = 0) -> int:
    """A seed for one random stream of one epoch, made from the run's seed."""
    return int(np.random.SeedSequence([seed, epoch, stream]).generate_state(1)[0])


def run_dir_name(protocol: Protocol, seed: int, setting: str | None = None) -> str:
    """The folder name of one run: ``<protocol>__seed<N>``, as the CLI and ``reproduce`` write it,
    or ``<protocol>__<setting>__seed<N>`` for one setting of a sweep."""
    return f"{protocol.name}__{setting}__seed{seed}" if setting else f"{protocol.name}__seed{seed}"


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


def open_run(run: RunDirectory, config: dict, resume: bool) -> dict | None:
    """The checkpoint of a resumable run of this configuration in ``run``; or, starting
    afresh, None, with the directory made and the configuration written."""
    if resume and run.checkpoint.exists():
        if json.loads(run.config.read_text()) != config:
            raise ValueError(f"{run.path} holds a run of another configuration; use another directory or resume=False")
        return json.loads(run.checkpoint.read_text())
    run.path.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run.config, config)
    return None


def jsonable(value):
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value
