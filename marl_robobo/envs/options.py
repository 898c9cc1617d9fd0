"""The options a task's environment takes, and a check of a table of them (a protocol's
``[env]``, the CLI's ``--env-option``) that names the option, the value and what is allowed."""

from __future__ import annotations

import inspect
import types
import typing

from marl_robobo.envs.predator_prey_v0 import PredatorPreyEnv
from marl_robobo.envs.single_agent import ForagingEnv, ObstacleAvoidanceEnv, RoboboTaskEnv
from marl_robobo.sim.scenario import ScenarioError
from marl_robobo.tasks.predator_prey import PreyRewards

ENV_CLASSES = {"obstacle_avoidance": ObstacleAvoidanceEnv, "foraging": ForagingEnv, "predator_prey": PredatorPreyEnv}
# set by whoever makes the environment (a protocol's stages, the CLI's --scenario and --steps)
NOT_OPTIONS = frozenset({"self", "task", "scenario", "max_steps", "max_cycles", "render_mode", "kwargs"})


def env_option_types(task: str) -> dict[str, object]:
    """Each option of the task's environment and its annotated type (``object`` where none)."""
    if task not in ENV_CLASSES:
        raise ValueError(f"no task {task!r}; tasks are {', '.join(ENV_CLASSES)}")
    cls = ENV_CLASSES[task]
    inits = [cls.__init__] + ([RoboboTaskEnv.__init__] if issubclass(cls, RoboboTaskEnv) else [])
    types: dict[str, object] = {}
    for init in inits:
        hints = typing.get_type_hints(init)
        for name in inspect.signature(init).parameters:
            if name not in NOT_OPTIONS:
                types.setdefault(name, hints.get(name, object))
    return types


def _coerce(value, kind):
    """``value`` as ``kind`` (float, int, str, bool, a union of them, PreyRewards), or raise TypeError."""
    if kind is object:
        return value
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        for member in typing.get_args(kind):
            if member is type(None):
                continue
            try:
                return _coerce(value, member)
            except TypeError:
                pass
        raise TypeError
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif kind is str:
        if isinstance(value, str):
            return value
    elif kind is PreyRewards:
        if isinstance(value, PreyRewards):
            return value
        if isinstance(value, dict) and set(value) <= {f.name for f in PreyRewards.__dataclass_fields__.values()}:
            return PreyRewards(**{k: _coerce(v, float) for k, v in value.items()})
    elif isinstance(value, kind if isinstance(kind, type) else object):
        return value
    raise TypeError


def _describe(kind) -> str:
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        return " or ".join(_describe(k) for k in typing.get_args(kind) if k is not type(None))
    names = {float: "a number", int: "a whole number", str: "a string", bool: "true or false",
             PreyRewards: "a table of survive, seen_close, captured"}  # fmt: skip
    return names.get(kind, getattr(kind, "__name__", str(kind)))


def check_env_options(task: str, options: dict, source: str = "<options>", key: str = "env") -> dict:
    """The options with their values made the option's type (8.0 for an int option is 8), or
    a :class:`~marl_robobo.sim.scenario.ScenarioError` naming ``source``, the option and what
    it takes. Values are then checked by the environment itself."""
    types = env_option_types(task)
    checked = {}
    for name, value in options.items():
        where = f"{key}.{name}" if key else name
        if name not in types:
            raise ScenarioError(source, where, f"an option of the {task} environment: {', '.join(sorted(types))}")
        try:
            checked[name] = _coerce(value, types[name])
        except TypeError:
            raise ScenarioError(source, where, _describe(types[name]), value) from None
    return checked
