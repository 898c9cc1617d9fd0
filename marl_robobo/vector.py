"""A native vector environment: many worlds stepped per worker process, batched through shared
memory, with Gymnasium's ``VectorEnv`` API.

Gymnasium's ``AsyncVectorEnv`` runs one environment per process and pickles every step's
observation and info through a pipe; here each worker holds a block of the environments and
writes their observations, rewards, ends and infos (all numbers, see the environments' Info
sections) straight into shared arrays, so a step costs one short message per worker::

    from marl_robobo.vector import RoboboVectorEnv

    envs = RoboboVectorEnv("foraging", num_envs=16, workers=2, observation="normalized")
    observations, infos = envs.reset(seed=0)
    observations, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())
    envs.close()

Sub-environment ``i`` is seeded ``seed + i`` and lives in one worker whatever the number of
workers, so a run is the same, bit for bit, on one worker or many. Episodes reset in the step
after they end (Gymnasium's next-step autoreset: that step's action is ignored).

:class:`ChaseVectorEnv` is the same for predator-prey, in PettingZoo's parallel style: dicts by
agent of arrays with a row per world, and the batched global ``state()``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import traceback
from functools import partial
from multiprocessing import shared_memory

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from marl_robobo.envs.options import ENV_CLASSES

SINGLE_ROBOT_TASKS = ("obstacle_avoidance", "foraging")


def _make(task: str, kwargs: dict):
    return ENV_CLASSES[task](**kwargs)


class _Buffers:
    """Named arrays in shared memory (or plain memory, for an in-process block)."""

    def __init__(self, specs: dict[str, tuple[tuple, str]], names: dict[str, str] | None = None, shared: bool = True):
        self.specs, self._blocks, self.arrays = specs, {}, {}
        for key, (shape, dtype) in specs.items():
            size = max(1, int(np.prod(shape)) * np.dtype(dtype).itemsize)
            if not shared:
                self.arrays[key] = np.zeros(shape, dtype)
                continue
            block = shared_memory.SharedMemory(name=names[key]) if names else shared_memory.SharedMemory(create=True, size=size)
            self._blocks[key] = block
            self.arrays[key] = np.ndarray(shape, dtype, buffer=block.buf)

    @property
    def names(self) -> dict[str, str]:
        return {key: block.name for key, block in self._blocks.items()}

    def close(self, unlink: bool = False) -> None:
        self.arrays = {}
        for block in self._blocks.values():
            block.close()
            if unlink:
                block.unlink()
        self._blocks = {}


class _Block:
    """The environments of one worker and the rows of the buffers they write."""

    def __init__(self, make, rows: list[int], buffers: _Buffers, info_keys: list[str]):
        self.envs, self.rows, self.buffers, self.info_keys = [make() for _ in rows], rows, buffers, info_keys
        self.ended = [False] * len(rows)

    def _write(self, results: list[tuple]) -> None:
        """Each environment's (observation, reward, terminated, truncated, info), into its row."""
        a = self.buffers.arrays
        # Row by row: numpy builds no array from a list of results (that cost 50 us per env).
        fields = a["observation"], a["reward"], a["terminated"], a["truncated"]
        info_fields = [(key, a["info." + key]) for key in self.info_keys]
        for row, (*values, info) in zip(self.rows, results):
            for array, value in zip(fields, values):
                array[row] = value
            for key, array in info_fields:
                array[row] = info[key]

    def reset(self, seeds: list[int | None]) -> None:
        results = []
        for env, row in zip(self.envs, self.rows):
            observation, info = env.reset(seed=seeds[row])
            results.append((observation, 0.0, False, False, info))
        self.ended = [False] * len(self.envs)
        self._write(results)

    def step(self) -> None:
        actions = self.buffers.arrays["action"][self.rows].tolist()
        results = []
        for k, (env, action) in enumerate(zip(self.envs, actions)):
            if self.ended[k]:  # next-step autoreset
                observation, info = env.reset()
                results.append((observation, 0.0, False, False, info))
                self.ended[k] = False
                continue
            result = env.step(action)
            results.append(result)
            self.ended[k] = result[2] or result[3]
        self._write(results)

    def close(self) -> None:
        for env in self.envs:
            env.close()


class _ChaseBlock(_Block):
    """A worker's predator-prey environments. Every possible agent has its row in every
    buffer: an agent that is done (a captured prey) keeps its last observation, gets reward 0
    and is marked inactive until its environment resets."""

    def __init__(self, make, rows: list[int], buffers: _Buffers, info_keys: dict[str, list[str]]):
        super().__init__(make, rows, buffers, info_keys)
        self.agents = list(self.envs[0].possible_agents)
        self._by_agent = {agent: self._fields(agent) for agent in self.agents}  # the buffers each agent writes

    def _fields(self, agent: str) -> tuple:
        a = self.buffers.arrays
        return (a[f"{agent}.reward"], a[f"{agent}.active"], a[f"{agent}.observation"], a[f"{agent}.terminated"],
                a[f"{agent}.truncated"], [(key, a[f"{agent}.info.{key}"]) for key in self.info_keys[agent]])  # fmt: skip

    def _write_env(self, row: int, env, observations: dict, rewards: dict, terminated: dict, truncated: dict, infos: dict) -> None:
        for agent in self.agents:
            reward, active, observation, term, trunc, info_fields = self._by_agent[agent]
            reward[row] = rewards.get(agent, 0.0)
            active[row] = agent in env.agents
            if agent not in observations:
                continue
            observation[row] = observations[agent]
            term[row], trunc[row] = terminated.get(agent, False), truncated.get(agent, False)
            info = infos[agent]
            for key, array in info_fields:
                array[row] = info[key]
        self.buffers.arrays["state"][row] = env.state()

    def _reset_env(self, row: int, env, seed) -> None:
        observations, infos = env.reset(seed=seed)
        self._write_env(row, env, observations, {}, {}, {}, infos)

    def reset(self, seeds: list[int | None]) -> None:
        for env, row in zip(self.envs, self.rows):
            self._reset_env(row, env, seeds[row])
        self.ended = [False] * len(self.envs)

    def step(self) -> None:
        a = self.buffers.arrays
        for k, (env, row) in enumerate(zip(self.envs, self.rows)):
            if self.ended[k]:  # next-step autoreset
                self._reset_env(row, env, None)
                self.ended[k] = False
                continue
            actions = {agent: int(a[f"{agent}.action"][row]) for agent in env.agents}
            self._write_env(row, env, *env.step(actions))
            self.ended[k] = not env.agents


def _worker(pipe, block_class, make, rows, specs, names, info_keys) -> None:
    import cv2

    cv2.setNumThreads(1)  # one core per worker: OpenCV's own threads would only contend for it
    buffers = _Buffers(specs, names)
    block = None
    try:
        block = block_class(make, rows, buffers, info_keys)
        pipe.send(("ok", None))
        while True:
            command, argument = pipe.recv()
            if command == "close":
                break
            try:
                block.reset(argument) if command == "reset" else block.step()
                pipe.send(("ok", None))
            except Exception as err:  # noqa: BLE001  (sent to the parent, which raises it)
                pipe.send(("error", f"{type(err).__name__}: {err}\n{traceback.format_exc()}"))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        if block is not None:
            block.close()
        buffers.close()
        pipe.close()


def _check_sizes(num_envs, workers) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    return min(workers or os.cpu_count() or 1, num_envs)


def _seeds(seed, num_envs: int) -> list[int | None]:
    if seed is None or isinstance(seed, (int, np.integer)):
        return [None if seed is None else int(seed) + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed must be an int or {num_envs} seeds, got {len(seeds)}")
    return seeds


class _Pool:
    """The blocks of environments: the first in this process, the others each in a worker
    process, all writing into the same buffers; a command runs on every block at once."""

    def __init__(self, block_class, make, num_envs: int, workers: int, specs: dict, info_keys):
        rows = [list(r) for r in np.array_split(np.arange(num_envs), workers)]
        self.closed, self.pipes, self.processes = False, [], []
        self.buffers = _Buffers(specs, shared=workers > 1)
        self.block = block_class(make, rows[0], self.buffers, info_keys)
        if workers == 1:
            return
        # not fork: a forked child of a process with threads (OpenCV's, a trainer's) can deadlock
        context = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        for block_rows in rows[1:]:
            parent, child = context.Pipe()
            process = context.Process(target=_worker, args=(child, block_class, make, block_rows, specs, self.buffers.names,
                                                            info_keys), daemon=True)  # fmt: skip
            process.start()
            child.close()
            self.pipes.append(parent)
            self.processes.append(process)
        self.wait()

    def wait(self) -> None:
        errors = []
        for pipe in self.pipes:
            try:
                status, message = pipe.recv()
            except EOFError:
                status, message = "error", "a worker process died"
            if status == "error":
                errors.append(message)
        if errors:
            self.close()
            raise RuntimeError("a vector env worker failed: " + errors[0])

    def command(self, command: str, argument=None) -> None:
        if self.closed:
            raise RuntimeError("the vector env is closed")
        for pipe in self.pipes:
            pipe.send((command, argument))
        try:
            self.block.reset(argument) if command == "reset" else self.block.step()
        finally:
            self.wait()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.block.close()
        for pipe in self.pipes:
            try:
                pipe.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for process in self.processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
        for pipe in self.pipes:
            pipe.close()
        self.buffers.close(unlink=bool(self.processes))

    def __del__(self):  # an env dropped unclosed still stops its workers and frees the memory
        try:
            self.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass


def _array_spec(value, num_envs: int) -> tuple[tuple, str]:
    value = np.asarray(value)
    return (num_envs, *value.shape), value.dtype.str


class RoboboVectorEnv(VectorEnv):
    """``num_envs`` copies of a single-robot task's environment (``"foraging"`` or
    ``"obstacle_avoidance"``, made with ``env_kwargs``), in ``workers`` processes (default: one
    per core, at most one per environment). This process is one of them: it steps the first
    block itself while the other workers step theirs, so k workers keep k cores busy."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task: str = "foraging", num_envs: int = 8, workers: int | None = None, **env_kwargs):
        if task not in SINGLE_ROBOT_TASKS:
            raise ValueError(f"task must be one of {', '.join(SINGLE_ROBOT_TASKS)}, got {task!r}")
        workers = _check_sizes(num_envs, workers)
        make = partial(_make, task, dict(env_kwargs))
        probe = make()
        _, info = probe.reset(seed=0)
        self.task, self.num_envs, self.workers = task, num_envs, workers
        self.single_observation_space, self.single_action_space = probe.observation_space, probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.spec, self.render_mode = None, None
        probe.close()
        self._info_keys = list(info)
        specs = {
            "observation": ((num_envs, *self.single_observation_space.shape), self.single_observation_space.dtype.str),
            "action": ((num_envs,), np.dtype(np.int64).str),
            "reward": ((num_envs,), np.dtype(np.float64).str),
            "terminated": ((num_envs,), np.dtype(np.bool_).str),
            "truncated": ((num_envs,), np.dtype(np.bool_).str),
            **{"info." + key: _array_spec(value, num_envs) for key, value in info.items()},
        }
        self._pool = _Pool(_Block, make, num_envs, workers, specs, self._info_keys)

    def _results(self, with_rewards: bool):
        a = self._pool.buffers.arrays
        everywhere = np.ones(self.num_envs, dtype=bool)
        info = {}
        for key in self._info_keys:
            info[key] = a["info." + key].copy()
            info["_" + key] = everywhere
        observation = a["observation"].copy()
        if not with_rewards:
            return observation, info
        return observation, a["reward"].copy(), a["terminated"].copy(), a["truncated"].copy(), info

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        self._pool.command("reset", _seeds(seed, self.num_envs))
        return self._results(with_rewards=False)

    def step(self, actions):
        if self._pool.closed:
            raise RuntimeError("the vector env is closed")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or actions.dtype.kind not in "iu":
            raise ValueError(f"actions must be {self.num_envs} integers, got shape {actions.shape} of {actions.dtype}")
        self._pool.buffers.arrays["action"][:] = actions
        self._pool.command("step")
        return self._results(with_rewards=True)

    def close_extras(self, **kwargs) -> None:
        self._pool.close()


def _make_chase(kwargs: dict):
    from marl_robobo.envs.predator_prey_v0 import parallel_env

    return parallel_env(**kwargs)


class ChaseVectorEnv:
    """``num_envs`` predator-prey worlds in PettingZoo's parallel style, batched: every dict is
    keyed by agent (all of ``possible_agents``) and holds an array with one row per world.
    ``active[agent]`` says whether the agent acts in its world's current episode; an inactive
    agent's action is ignored and its reward is 0. ``state()`` is ``(num_envs, state_dim)``.
    A world whose agents are all done resets in the next step (its actions ignored), as in
    :class:`RoboboVectorEnv`, with whose ``workers`` it shares the layout and the guarantee: one
    worker or many give the same run. ``env_kwargs`` go to ``predator_prey_v0.parallel_env``."""

    def __init__(self, num_envs: int = 8, workers: int | None = None, **env_kwargs):
        workers = _check_sizes(num_envs, workers)
        make = partial(_make_chase, dict(env_kwargs))
        probe = make()
        _, infos = probe.reset(seed=0)
        self.num_envs, self.workers = num_envs, workers
        self.possible_agents = list(probe.possible_agents)
        self._single = {a: (probe.observation_space(a), probe.action_space(a)) for a in self.possible_agents}
        self.state_space = batch_space(probe.state_space, num_envs)
        self._info_keys = {a: list(infos[a]) for a in self.possible_agents}
        specs = {"state": _array_spec(probe.state(), num_envs)}
        for a in self.possible_agents:
            space = self._single[a][0]
            specs.update({
                f"{a}.observation": ((num_envs, *space.shape), space.dtype.str), f"{a}.action": ((num_envs,), np.dtype(np.int64).str),
                f"{a}.reward": ((num_envs,), np.dtype(np.float64).str), f"{a}.terminated": ((num_envs,), np.dtype(np.bool_).str),
                f"{a}.truncated": ((num_envs,), np.dtype(np.bool_).str), f"{a}.active": ((num_envs,), np.dtype(np.bool_).str),
                **{f"{a}.info.{key}": _array_spec(value, num_envs) for key, value in infos[a].items()},
            })  # fmt: skip
        probe.close()
        self._pool = _Pool(_ChaseBlock, make, num_envs, workers, specs, self._info_keys)

    def observation_space(self, agent: str):
        return batch_space(self._single[agent][0], self.num_envs)

    def action_space(self, agent: str):
        return batch_space(self._single[agent][1], self.num_envs)

    @property
    def active(self) -> dict[str, np.ndarray]:
        a = self._pool.buffers.arrays
        return {agent: a[f"{agent}.active"].copy() for agent in self.possible_agents}

    def state(self) -> np.ndarray:
        return self._pool.buffers.arrays["state"].copy()

    def _per_agent(self, field: str) -> dict[str, np.ndarray]:
        a = self._pool.buffers.arrays
        return {agent: a[f"{agent}.{field}"].copy() for agent in self.possible_agents}

    def _infos(self) -> dict[str, dict[str, np.ndarray]]:
        a = self._pool.buffers.arrays
        return {agent: {key: a[f"{agent}.info.{key}"].copy() for key in keys} for agent, keys in self._info_keys.items()}

    def reset(self, seed: int | list[int | None] | None = None, options: dict | None = None):
        self._pool.command("reset", _seeds(seed, self.num_envs))
        return self._per_agent("observation"), self._infos()

    def step(self, actions: dict):
        if self._pool.closed:
            raise RuntimeError("the vector env is closed")
        if not isinstance(actions, dict) or set(actions) != set(self.possible_agents):
            got = sorted(actions) if isinstance(actions, dict) else type(actions).__name__
            raise ValueError(f"actions must be a dict with an array of {self.num_envs} actions for each of {self.possible_agents}, got {got}")
        for agent, values in actions.items():
            values = np.asarray(values)
            if values.shape != (self.num_envs,) or values.dtype.kind not in "iu":
                raise ValueError(f"actions[{agent!r}] must be {self.num_envs} integers, got shape {values.shape} of {values.dtype}")
            self._pool.buffers.arrays[f"{agent}.action"][:] = values
        self._pool.command("step")
        return (self._per_agent("observation"), self._per_agent("reward"), self._per_agent("terminated"),
                self._per_agent("truncated"), self._infos())  # fmt: skip

    def close(self) -> None:
        self._pool.close()
