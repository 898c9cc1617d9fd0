"""Run folders: where one training run keeps its files, and the seeds of its random streams.

A run directory holds ``config.json`` (protocol, seed, overrides), ``metrics.csv`` (one row per
epoch, and per agent in predator-prey), the latest tables (``q_table.json``, or one
``q_table_<agent>.json`` per learning robot in predator-prey) and ``checkpoint.json``. A
protocol with an active ``[refine]`` table trains each restart into ``restart<k>/`` and writes
the refined table, every restart's metrics and ``refine.csv``.

A run advances as one step: ``checkpoint.json``, written atomically, holds everything of the
last completed epoch (the tables and the metrics so far), and the other files are copies of it,
rewritten from it on resume. A kill at any point leaves either epoch k or epoch k + 1, whole.
One process at a time writes a run folder: :func:`locked` refuses a second, naming the first.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import shutil
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from marl_robobo.learning import QTable
from marl_robobo.learning.qtable import write_json_atomic, write_text_atomic

if TYPE_CHECKING:
    import pandas as pd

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


PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


def check_plain_name(name: str, what: str = "a protocol name") -> str:
    """``name`` if it can name a folder inside another (no separators, no leading dot)."""
    if not isinstance(name, str) or not PLAIN_NAME.fullmatch(name):
        raise ValueError(f"{what} must be letters, digits, '_', '.' and '-' (not starting with '.' or '-'), got {name!r}")
    return name


class RunLocked(RuntimeError):
    """Another process is writing the run folder."""


LOCK_NAME = ".lock"


@contextmanager
def locked(run: RunDirectory):
    """Hold the run folder's lock for the block: a second writer, in this process or another,
    is refused with a :class:`RunLocked` that names the holder. The operating system releases
    the lock when its holder dies, however it dies."""
    import fcntl

    run.path.mkdir(parents=True, exist_ok=True)
    fd = os.open(run.path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.read(fd, 500).decode("utf-8", "replace").strip() or "another process"
        os.close(fd)
        raise RunLocked(f"{run.path} is being written by {holder}; wait for it to end, or train into another --out") from None
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"process {os.getpid()} on {socket.gethostname()} since {time.strftime('%Y-%m-%d %H:%M:%S')}".encode())
        yield
    finally:
        os.ftruncate(fd, 0)
        os.close(fd)  # closing the descriptor releases the lock


def clean_temporaries(folder: Path) -> None:
    """Remove the ``.*.tmp`` files an interrupted atomic write leaves behind."""
    for stray in folder.rglob(".*.tmp"):
        stray.unlink(missing_ok=True)


def clear_run(run: RunDirectory) -> None:
    """Empty a run folder of everything a run wrote (its lock stays, held by the caller)."""
    for entry in run.path.iterdir():
        if entry.name == LOCK_NAME:
            continue
        shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()


def open_run(run: RunDirectory, config: dict, resume: bool) -> dict | None:
    """The checkpoint of a resumable run of this configuration in ``run``; or, starting
    afresh, None, with the folder emptied (``resume`` False) or made, and the configuration
    written. Call it holding the folder's lock."""
    run.path.mkdir(parents=True, exist_ok=True)
    clean_temporaries(run.path)
    if resume and run.checkpoint.exists():
        if json.loads(run.config.read_text()) != config:
            raise ValueError(f"{run.path} holds a run of another configuration; train into another --out, or start it again with --fresh")
        return json.loads(run.checkpoint.read_text())
    if not resume:
        clear_run(run)
    else:  # no checkpoint: nothing completed, start clean
        for leftover in (run.metrics, run.checkpoint, *run.path.glob("q_table*.json")):
            leftover.unlink(missing_ok=True)
    write_json_atomic(run.config, config)
    return None


def _files(folder, suffixes: tuple[str, ...], prefix: str = "") -> list[tuple[str, object]]:
    """The files under ``folder`` (a path, or an ``importlib.resources`` folder, as an
    installed namespace package's is) whose names end in ``suffixes``, as (path below
    ``folder``, file), compiled code's folders left out."""
    found = []
    for entry in folder.iterdir():
        if entry.is_dir() and entry.name != "__pycache__":
            found += _files(entry, suffixes, f"{prefix}{entry.name}/")
        elif entry.is_file() and entry.name.endswith(suffixes):
            found.append((prefix + entry.name, entry))
    return found


@functools.cache
def code_digest() -> str:
    """A SHA-256 (hex) of the library as installed (:func:`library_digest`), made once."""
    import marl_robobo
    from marl_robobo.sim.scenario import builtin_dir

    return library_digest(Path(marl_robobo.__file__).parent, builtin_dir())


def library_digest(package, scenarios) -> str:
    """A SHA-256 (hex) of a library's modules and data files (``.py`` and ``.txt`` under the
    folder ``package``, but for its ``scenarios/``) and its built-in scenarios, protocols and
    reality profiles (``.toml`` under the folder ``scenarios``), by path and content: a
    development checkout changes it with every edit to what makes a score, the version or not."""
    modules = [(name, entry) for name, entry in _files(Path(package), (".py", ".txt")) if not name.startswith("scenarios/")]
    digest = hashlib.sha256()
    for part, files in (("modules", modules), ("scenarios", _files(scenarios, (".toml",)))):
        digest.update(part.encode() + b"\0")
        for name, entry in sorted(files, key=lambda item: item[0]):
            digest.update(name.encode() + b"\0" + entry.read_bytes() + b"\0")
    return digest.hexdigest()


def run_digest(run_dir: str | Path, snapshots: bool = False):
    """A SHA-256 (a ``hashlib`` object, to update further) of a run's ``config.json`` and
    tables, by name and content, with ``snapshots`` its snapshots' tables too, and of the
    library's version and code (:func:`code_digest`): what a score kept for the run was made
    from and by."""
    from marl_robobo import __version__

    run = Path(run_dir).resolve()
    files = [run / "config.json", *sorted(run.glob("q_table*.json"))]
    if snapshots:
        files += sorted(run.glob("snapshots/epoch*/q_table*.json"))
    digest = hashlib.sha256(f"marl_robobo {__version__} {code_digest()}\0".encode())
    for path in files:
        digest.update(path.relative_to(run).as_posix().encode() + b"\0" + path.read_bytes())
    return digest


def kept_path(folder: str | Path, name: str, digests: list[str], settings) -> Path:
    """Where a score is kept in ``folder``: ``<name>-<digest>.csv``, the digest made from the
    runs' digests (:func:`run_digest`'s, in hex) and the JSON of ``settings``, so that another
    run, table, version or setting names another file."""
    digest = hashlib.sha256("\0".join(digests).encode() + b"\0" + json.dumps(settings, sort_keys=True, default=str).encode())
    return Path(folder) / f"{name}-{digest.hexdigest()[:16]}.csv"


def kept_table(path: Path | None, make: Callable[[], pd.DataFrame], **read_options) -> pd.DataFrame:
    """The table kept at ``path`` (a CSV, read with ``pandas.read_csv``'s ``read_options``);
    or, where none is, ``make()``'s, then kept there, whole or not at all. None: not kept."""
    import pandas as pd

    if path is not None and path.is_file():
        return pd.read_csv(path, **read_options)
    table = make()
    if path is not None:
        write_text_atomic(path, table.to_csv(index=False))
    return table


def say_kept(kept: int, total: int, things: str, done: str, keep: str | Path) -> None:
    """Say on stderr, where some are, how many of ``total`` ``things`` a rerun takes from the
    folder ``keep`` (``done`` with these settings), and that the others are done now."""
    if kept:
        print(f"{kept} of {total} {things} already {done} with these settings (kept in {keep}); the others are {done} now", file=sys.stderr)


def jsonable(value):
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value
