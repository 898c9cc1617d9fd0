"""Frames of one episode of a policy, for GIFs: a single-robot task or predator-prey.

Every frame carries a band a newcomer can read: what drives the robots (protocol and seed, or
the baseline), the step, each agent's state and action, and a legend (which colour is which
robot, food, the IR rays, the heading arrow); a crash, an eaten item and a capture are ringed
on the map for a few frames.
"""

from __future__ import annotations

import numpy as np

from marl_robobo.experiments.policies import chase_drivers
from marl_robobo.experiments.protocols import ENVS

MARK_FRAMES = 4  # frames a ring stays on the map
CRASH, EATEN, CAPTURE = (220, 0, 220), (0, 120, 255), (255, 160, 0)  # RGB rings, unlike any colour of the map
EVENTS = {"crash": CRASH, "eaten": EATEN, "capture": CAPTURE}


class _Annotator:
    """Rings events on the map for a few frames and writes the caption band under each frame."""

    def __init__(self, world, size: int, label: str, events: tuple[str, ...]):
        from marl_robobo.sim.render import legend_of

        self.world, self.size, self.label = world, size, label
        self.legend = [*legend_of(world), *((EVENTS[e], f"ring: {e}") for e in events)]
        self.marks: list[list] = []  # [x, y, colour, frames left]

    def ring(self, x: float, y: float, colour) -> None:
        self.marks.append([float(x), float(y), colour, MARK_FRAMES])

    def frame(self, image: np.ndarray, step: int, lines: list[str], note: str = "") -> np.ndarray:
        from marl_robobo.sim.render import caption, mark

        image = image.copy()
        for m in self.marks:
            mark(image, self.world, self.size, m[0], m[1], m[2])
            m[3] -= 1
        self.marks = [m for m in self.marks if m[3] > 0]
        return caption(image, [f"{self.label}   step {step}" + (f", {note}" if note else ""), *lines], self.legend)


def render_episode(
    policy, task: str, scenario, steps: int, seed: int = 0, size: int = 360, env_options: dict | None = None,
    progress: bool = False, label: str | None = None,
) -> list[np.ndarray]:  # fmt: skip
    """RGB frames (top-down view and camera, with the caption band) of one episode of a
    single-robot policy; ``label`` names what drives it (default: the policy's name)."""
    from tqdm import tqdm

    env = ENVS[task](scenario=scenario, max_steps=steps, render_mode="rgb_array", render_size=size, **(env_options or {}))
    policy.check(env)
    rng = np.random.default_rng(seed)
    state, info = env.reset(seed=seed)
    events = ("crash", "eaten") if env.scenario.food.count else ("crash",)
    notes = _Annotator(env.world, size, label or policy.name, events)
    names = env.task.states
    frames = [notes.frame(env.render(), 0, [f"state {names[state]}"])]
    for step in tqdm(range(1, steps + 1), desc=f"render {task}", unit="step", leave=False, disable=not progress):
        action = policy.act(state, info, rng)
        state, _, terminated, truncated, info = env.step(action)
        x, y, _ = env.world.poses[0]
        if info["crash"]:
            notes.ring(x, y, CRASH)
        for _, food in env.world.events.food_eaten:
            notes.ring(*env.world.food_positions[food], EATEN)
        frames.append(notes.frame(env.render(), step, [f"state {names[state]}, action {env.task.actions[action].name}"]))
        if terminated or truncated:
            break
    return frames


def render_chase(
    tables: dict, scenario, steps: int, seed: int = 0, size: int = 360, env_options: dict | None = None,
    progress: bool = False, policy: str = "learned", label: str | None = None,
) -> list[np.ndarray]:  # fmt: skip
    """RGB frames of one predator-prey episode, with the caption band: agents with a table act
    greedily on it, the others uniformly at random; with ``policy="braitenberg"``, the
    predators follow the Braitenberg baseline. ``label`` names what drives them."""
    from tqdm import tqdm

    from marl_robobo.envs.predator_prey_v0 import parallel_env
    from marl_robobo.learning import greedy_action

    env = parallel_env(scenario=scenario, max_cycles=steps, render_mode="rgb_array", render_size=size, **(env_options or {}))
    rng = np.random.default_rng(seed)
    drivers = chase_drivers(env, policy)
    observations, infos = env.reset(seed=seed)
    notes = _Annotator(env.world, size, label or policy, ("crash", "capture"))

    def lines(actions: dict) -> list[str]:
        """A line per agent, whether or not it is still in the episode: every frame the same height."""
        out = []
        for a in env.possible_agents:
            if a in env.agents:
                out.append(f"{a}: {env.describe(a)['state_name']}" + (f", {env.task.actions[actions[a]].name}" if a in actions else ""))
            else:
                out.append(f"{a}: " + ("caught" if env.robot_of[a] in env.captured_robots else "done"))
        return out

    frames = [notes.frame(env.render(), 0, lines({}))]
    touching = [set() for _ in env.world.robots]
    for step in tqdm(range(1, steps + 1), desc="render predator_prey", unit="step", leave=False, disable=not progress):
        if not env.agents:
            break
        actions = {}
        for a in env.agents:
            if a in drivers:
                actions[a] = drivers[a].act(int(observations[a]), infos[a], rng)
            elif a in tables:
                actions[a] = greedy_action(tables[a].values[int(observations[a])], rng)
            else:
                actions[a] = int(rng.integers(len(env.task.actions)))
        acting, caught = list(env.agents), env.captured_robots
        observations, _, _, _, infos = env.step(actions)
        poses = env.world.poses
        for i, contacts in enumerate(env.world.events.contacts):
            hits = {k for k in contacts if k in ("wall", "obstacle")}
            if hits - touching[i]:  # a contact with a wall or an obstacle began
                notes.ring(poses[i, 0], poses[i, 1], CRASH)
            touching[i] = hits
        for i in env.captured_robots - caught:
            notes.ring(poses[i, 0], poses[i, 1], CAPTURE)
        over = "" if env.agents else ("all prey caught" if env.captured == len(env.prey) else "time up")
        frames.append(notes.frame(env.render(), step, lines({a: actions[a] for a in acting if a in env.agents}), over))
    return frames
