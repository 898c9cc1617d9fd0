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
import tempfile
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
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise QTableMismatch(f"{path}: not a JSON Q-table ({err})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise QTableMismatch(f"{path}: not a {FORMAT} file")
        missing = [k for k in ("task", "states", "actions", "values") if k not in data]
        if missing:
            raise QTableMismatch(f"{path}: missing {', '.join(missing)}")
        return cls(
            data["task"], data["states"], data["actions"], np.array(data["values"], dtype=float),
            data.get("hyperparameters", {}), data.get("metadata", {}),
        )  # fmt: skip


def write_json_atomic(path: str | Path, data) -> Path:
    """Write JSON so that an interruption leaves either the old file or the new one, whole."""
    return write_text_atomic(path, json.dumps(data, indent=1) + "\n")


def write_text_atomic(path: str | Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
