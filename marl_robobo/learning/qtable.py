"""A Q-table: an array of values with labelled axes, saved as plain JSON.

The file is meant to be read by anything, a script on a real robot included, without this
library::

    {"format": "marl_robobo.qtable/1", "task": "obstacle_avoidance",
     "states": ["object_front", ...], "actions": ["forwards", ...],
     "values": [[0.0, ...], ...], "hyperparameters": {...}, "metadata": {...}}

``values[s][a]`` is the value of action ``a`` in state ``s``. Writes are atomic: the table
goes to a temporary file beside the target, which then replaces it.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "marl_robobo.qtable/1"


class QTableMismatch(ValueError):
    """A saved table does not fit the environment it is loaded for."""


@dataclass
class QTable:
    task: str
    states: tuple[str, ...]
    actions: tuple[str, ...]
    values: np.ndarray = None  # (states, actions); zeros when not given
    hyperparameters: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.states, self.actions = tuple(self.states), tuple(self.actions)
        if self.values is None:
            self.values = np.zeros((len(self.states), len(self.actions)))
        self.values = np.asarray(self.values, dtype=float)
        if self.values.shape != (len(self.states), len(self.actions)):
            raise QTableMismatch(
                f"values have shape {self.values.shape}, expected ({len(self.states)} states, {len(self.actions)} actions)"
            )

    def check_fits(self, task: str, states, actions) -> None:
        """Raise :class:`QTableMismatch` unless the table has these labels, in this order."""
        problems = []
        if task != self.task:
            problems.append(f"task {self.task!r} where {task!r} is expected")
        for axis, mine, theirs in (("states", self.states, tuple(states)), ("actions", self.actions, tuple(actions))):
            if mine != theirs:
                problems.append(f"{axis} {list(mine)} where {list(theirs)} are expected")
        if problems:
            raise QTableMismatch("the Q-table does not fit: " + "; ".join(problems))

    def greedy_policy(self) -> dict[str, str]:
        """The best action's label for every state (the first on ties)."""
        return {s: self.actions[int(np.argmax(row))] for s, row in zip(self.states, self.values)}

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "task": self.task,
            "states": list(self.states),
            "actions": list(self.actions),
            "values": self.values.tolist(),
            "hyperparameters": self.hyperparameters,
            "metadata": self.metadata,
        }

    def save(self, path: str | Path) -> Path:
        return write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> "QTable":
        path = Path(path)
        if path.is_dir():
            raise QTableMismatch(f"{path}: a folder, not a Q-table file (a run folder's table is {path / 'q_table.json'})")
        try:
            data = json.loads(path.read_bytes().decode("utf-8"))
        except UnicodeDecodeError:
            raise QTableMismatch(f"{path}: not a Q-table (not UTF-8 text)") from None
        except json.JSONDecodeError as err:
            raise QTableMismatch(f"{path}: not a JSON Q-table ({err})") from None
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data, source: str = "<memory>") -> "QTable":
        """A table from what :meth:`to_dict` gives, checked: labels are strings, values a full
        grid of finite numbers."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise QTableMismatch(f"{source}: not a {FORMAT} file")
        missing = [k for k in ("task", "states", "actions", "values") if k not in data]
        if missing:
            raise QTableMismatch(f"{source}: missing {', '.join(missing)}")
        for key in ("states", "actions"):
            labels = data[key]
            if not isinstance(labels, list) or not labels or not all(isinstance(x, str) for x in labels):
                raise QTableMismatch(f"{source}: {key}: expected a non-empty list of names, got {labels!r:.80}")
        values = data["values"]
        shape = (len(data["states"]), len(data["actions"]))
        rows_ok = isinstance(values, list) and len(values) == shape[0] and all(isinstance(r, list) and len(r) == shape[1] for r in values)
        if not rows_ok:
            raise QTableMismatch(f"{source}: values: expected {shape[0]} rows of {shape[1]} numbers (states x actions)")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for row in values for v in row):
            raise QTableMismatch(f"{source}: values: expected numbers only")
        array = np.array(values, dtype=float)
        if not np.isfinite(array).all():
            s, a = np.argwhere(~np.isfinite(array))[0]
            raise QTableMismatch(f"{source}: values: {array[s, a]} for state {data['states'][s]!r}, action "
                                 f"{data['actions'][a]!r}; a Q-table holds finite numbers")  # fmt: skip
        return cls(data["task"], data["states"], data["actions"], array, data.get("hyperparameters", {}), data.get("metadata", {}))


def _plain(value):
    """numpy scalars as the Python numbers JSON writes."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def write_json_atomic(path: str | Path, data) -> Path:
    """Write JSON so that an interruption leaves either the old file or the new one, whole."""
    return write_text_atomic(path, json.dumps(data, indent=1, default=_plain) + "\n")


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write text to a temporary file beside ``path`` (``.<name>.<random>.tmp``), then rename it
    over ``path``. The file gets the usual permissions (0644 under the common umask), not the
    owner-only ones of a temporary file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
