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
        a, rows = self.buffers.arrays, self.rows
        observations, rewards, terminated, truncated, infos = zip(*results)
        a["observation"][rows] = observations
        a["reward"][rows], a["terminated"][rows], a["truncated"][rows] = rewards, terminated, truncated
        for key in self.info_keys:
            a["info." + key][rows] = [info[key] for info in infos]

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


def _worker(pipe, make, rows, specs, names, info_keys) -> None:
    import cv2

    cv2.setNumThreads(1)  # one core per worker: OpenCV's own threads would only contend for it
    buffers = _Buffers(specs, names)
    block = None
    try:
        block = _Block(make, rows, buffers, info_keys)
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


class RoboboVectorEnv(VectorEnv):
    """``num_envs`` copies of a single-robot task's environment (``"foraging"`` or
    ``"obstacle_avoidance"``, made with ``env_kwargs``), in ``workers`` processes (default: one
    per core, at most one per environment). This process is one of them: it steps the first
    block itself while the other workers step theirs, so k workers keep k cores busy."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task: str = "foraging", num_envs: int = 8, workers: int | None = None, **env_kwargs):
        if task not in SINGLE_ROBOT_TASKS:
            raise ValueError(f"task must be one of {', '.join(SINGLE_ROBOT_TASKS)}, got {task!r}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        workers = min(workers or os.cpu_count() or 1, num_envs)
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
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
        }
        for key, value in info.items():
            value = np.asarray(value)
            specs["info." + key] = ((num_envs, *value.shape), value.dtype.str)
        rows = [list(r) for r in np.array_split(np.arange(num_envs), workers)]
        self._closed, self._pipes, self._processes = False, [], []
        self._buffers = _Buffers(specs, shared=workers > 1)
        self._block = _Block(make, rows[0], self._buffers, self._info_keys)
        if workers == 1:
            return
        # not fork: a forked child of a process with threads (OpenCV's, a trainer's) can deadlock
        context = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        for block_rows in rows[1:]:
            parent, child = context.Pipe()
            process = context.Process(target=_worker, args=(child, make, block_rows, specs, self._buffers.names, self._info_keys),
                                      daemon=True)  # fmt: skip
            process.start()
            child.close()
            self._pipes.append(parent)
            self._processes.append(process)
        self._wait()

    # ------------------------------------------------------------------ plumbing

    def _wait(self) -> None:
        errors = []
        for pipe in self._pipes:
            try:
                status, message = pipe.recv()
            except EOFError:
                status, message = "error", "a worker process died"
            if status == "error":
                errors.append(message)
        if errors:
            self.close()
            raise RuntimeError("a vector env worker failed: " + errors[0])

    def _command(self, command: str, argument=None) -> None:
        if self._closed:
            raise RuntimeError("the vector env is closed")
        for pipe in self._pipes:
            pipe.send((command, argument))
        try:
            self._block.reset(argument) if command == "reset" else self._block.step()
        finally:
            self._wait()

    def _results(self, with_rewards: bool):
        a = self._buffers.arrays
        everywhere = np.ones(self.num_envs, dtype=bool)
        info = {}
        for key in self._info_keys:
            info[key] = a["info." + key].copy()
            info["_" + key] = everywhere
        observation = a["observation"].copy()
        if not with_rewards:
            return observation, info
        return observation, a["reward"].copy(), a["terminated"].copy(), a["truncated"].copy(), info

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
        self._command("reset", seeds)
        return self._results(with_rewards=False)

    def step(self, actions):
        if self._closed:
            raise RuntimeError("the vector env is closed")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or actions.dtype.kind not in "iu":
            raise ValueError(f"actions must be {self.num_envs} integers, got shape {actions.shape} of {actions.dtype}")
        self._buffers.arrays["action"][:] = actions
        self._command("step")
        return self._results(with_rewards=True)

    def close_extras(self, **kwargs) -> None:
        if self._closed:
            return
        self._closed = True
        self._block.close()
        for pipe in self._pipes:
            try:
                pipe.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for process in self._processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
        for pipe in self._pipes:
            pipe.close()
        self._buffers.close(unlink=bool(self._processes))

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass
