"""What the Gymnasium and PettingZoo environments share: option checks, the default IR state
settings of a scenario, and the feature-vector observation."""

from __future__ import annotations

import dataclasses

import numpy as np
from gymnasium import spaces

from marl_robobo.sim.geometry import IR_NAMES, WHEEL_SEPARATION
from marl_robobo.sim.reality import RealityProfile, RealityRanges, load_reality
from marl_robobo.sim.scenario import Scenario
from marl_robobo.sim.sensors import hardware_curve, max_reading, simulated_equivalent
from marl_robobo.sim.vision import Blob
from marl_robobo.tasks.perception import IRStates

OBSERVATION_MODES = ("discrete", "features", "normalized")


def check_modes(observation: str, render_mode: str | None, render_modes: list[str]) -> None:
    if observation not in OBSERVATION_MODES:
        raise ValueError(f"observation must be one of {', '.join(map(repr, OBSERVATION_MODES))}, got {observation!r}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {render_modes} or None, got {render_mode!r}")


def ir_states(scenario: Scenario, threshold: float | None, priority: str = "front") -> IRStates:
    """IR state settings for the scenario's IR response. ``threshold`` is in simulated-response
    units, a distance (see :mod:`marl_robobo.tasks.perception`), on either response. On the
    hardware curve, which saturates about 6 cm from a surface, the paper's crash is a reading
    at 90 % of the largest one."""
    options = {"priority": priority, "response": scenario.ir.response}
    if threshold is not None:
        options["threshold"] = threshold
    if scenario.ir.response == "hardware":
        curve = hardware_curve()
        front = IR_NAMES.index("FrontC")
        peak = np.where(np.arange(len(IR_NAMES)) == front, 0.9 * curve.peak, 0.0)
        options["near_max"] = float(simulated_equivalent(peak)[front])
    return IRStates(**options)


def reality_options(reality, reality_ranges) -> tuple[RealityProfile, RealityRanges]:
    """The profile (a name, a path, a profile; None: nominal) and the randomization ranges
    (``{section: {field: [low, high]}}`` or :class:`RealityRanges`) an environment runs under."""
    profile = load_reality(reality)
    if isinstance(reality_ranges, RealityRanges):
        return profile, reality_ranges
    return profile, RealityRanges.parse(reality_ranges or {}, "env options", "reality_ranges")


def draw_reality(world, task, profile: RealityProfile, ranges: RealityRanges, rng) -> tuple[object, dict[str, object]]:
    """Put the world under one draw of the ranges around ``profile`` (from ``rng``, the env's
    generator) for its next reset. Returns the task, its IR states calibrated to the drawn
    response curve (a robot's owner calibrates to theirs), and the drawn values (``{}``
    without ranges)."""
    if not ranges:
        return task, {}
    drawn_profile, drawn = ranges.draw(profile, rng)
    world.set_reality(drawn_profile)
    ir, scenario = task.ir, world.scenario
    if ir.response != scenario.ir.response:
        task = dataclasses.replace(task, ir=ir_states(scenario, ir.threshold, ir.priority))
    return task, drawn


def _whole_steps(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int) and value >= 1


def check_last_seen_steps(value) -> None:
    """``last_seen_steps``, how long "last seen" lasts (see :func:`~marl_robobo.tasks.perception.target_state`)."""
    if value is not None and not _whole_steps(value):
        raise ValueError(f"last_seen_steps must be a whole number of steps >= 1 (or None: until the next sighting, the default), got {value!r}")


def check_search_steps(value, last_seen_steps: int | None) -> None:
    """``search_steps``, after how many steps out of view "nothing" is "nothing_searching"
    (see :func:`~marl_robobo.tasks.perception.target_state`): longer than "last seen" lasts."""
    if value is None:
        return
    if not _whole_steps(value):
        raise ValueError(f"search_steps must be a whole number of steps >= 1 (or None: no searching state, the default), got {value!r}")
    if last_seen_steps is not None and value <= last_seen_steps:
        raise ValueError(f"search_steps ({value}) must be longer than last_seen_steps ({last_seen_steps}): "
                         "searching starts after \"last seen\" has ended")  # fmt: skip


def controller_record(actions, ir: IRStates, blobs=None, detector=None, target: dict | None = None) -> dict:
    """What a script without this library needs to run a table: each action's wheel commands
    (and whether it spins in place half of the time), and the perception settings: the IR
    groups, priority and threshold (in simulated-response units, a distance: see
    :mod:`marl_robobo.tasks.perception` for the hardware curve's conversion), the blob settings
    and colour thresholds, and the target states' options (``target``: which outranks which,
    how long "last seen" lasts, when searching starts)."""
    keep = ("threshold", "priority", *IRStates.GROUPS)
    record = {
        "actions": {a.name: {"left": a.left, "right": a.right, "spin": a.spin} for a in actions},
        "ir": {name: getattr(ir, name) for name in keep},
        "ir_order": list(IR_NAMES),
    }
    if blobs is not None:
        record["blobs"] = dataclasses.asdict(blobs)
    if detector is not None:
        record["colours"] = {t.name: dataclasses.asdict(t) for t in detector.thresholds}
    if target is not None:
        record["target"] = target
    return record


def feature_space_high(scenario: Scenario, with_blob: bool) -> np.ndarray:
    """Upper bounds of the feature vector: eight IR readings, then four blob features."""
    return np.concatenate((np.full(len(IR_NAMES), max_reading(scenario.ir)), np.ones(4 if with_blob else 0))).astype(np.float32)


def features(readings: np.ndarray, blob: Blob | None, with_blob: bool, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The feature vector: the eight readings, then whether the blob is seen, its centroid x and
    y (shares of the frame) and its area share."""
    values = list(readings)
    if with_blob:
        values += [1.0, blob.x, blob.cy / blob.frame_height, blob.area_fraction] if blob else [0.0, 0.0, 0.0, 0.0]
    return np.clip(np.array(values, dtype=np.float32), low, high)


def feature_space(mode: str, high: np.ndarray) -> spaces.Box:
    """``features``: Box(0, high), the readings in raw units; ``normalized``: Box(0, 1), each
    feature divided by its largest value."""
    top = high if mode == "features" else np.ones_like(high)
    return spaces.Box(np.zeros_like(high), top.astype(np.float32), dtype=np.float32)


def feature_observation(mode: str, readings: np.ndarray, blob: Blob | None, with_blob: bool, high: np.ndarray) -> np.ndarray:
    """The observation of a ``features`` or ``normalized`` space (see :func:`feature_space`)."""
    vector = features(readings, blob, with_blob, np.zeros_like(high), high)
    return vector if mode == "features" else (vector / high).astype(np.float32)


# ----------------------------------------------------------------------------- global state

STATE_PER_ROBOT = ("x", "y", "cos_heading", "sin_heading", "vx", "vy", "turn_rate")


def state_labels(scenario: Scenario, flags: tuple[str, ...] = ()) -> list[str]:
    """The name of each entry of :func:`world_state` (``robot_0.x`` ...)."""
    labels = [f"{r.name}.{q}" for r in scenario.robots for q in STATE_PER_ROBOT]
    labels += [f"food_{k}.present" for k in range(scenario.food.count)]
    return labels + list(flags) + ["time"]


def world_state(world, flags: list[float], steps: int, max_steps: int) -> np.ndarray:
    """The world as one float32 vector in [-1, 1], the same length for a scenario: per robot its
    position (a share of the arena's width and length), heading (cos, sin), velocity and turn
    rate (shares of twice the wheels' top speed, and of the turn rate that gives, clipped);
    then each food item's presence, the caller's ``flags`` (0 or 1) and the share of the
    episode gone."""
    sc = world.scenario
    top, poses, vel = 2.0 * sc.drive.max_speed, world.poses, world.velocities
    turn = 2.0 * top / WHEEL_SEPARATION
    robots = np.column_stack([
        poses[:, 0] / sc.arena.width, poses[:, 1] / sc.arena.length, np.cos(poses[:, 2]), np.sin(poses[:, 2]),
        vel[:, 0] / top, vel[:, 1] / top, vel[:, 2] / turn,
    ])  # fmt: skip
    parts = [robots.ravel(), world.food_active.astype(float), np.asarray(flags, dtype=float), [min(steps / max_steps, 1.0)]]
    return np.clip(np.concatenate(parts), -1.0, 1.0).astype(np.float32)


# ----------------------------------------------------------------------------- human rendering


def show_frame(frame: np.ndarray, viewer, title: str):
    """Show an RGB frame in a Matplotlib window, reusing ``viewer`` (what this returned last time,
    or None); on a non-interactive backend (a headless machine) the figure is drawn unseen."""
    import matplotlib.pyplot as plt

    if viewer is None:
        figure, axes = plt.subplots(num=title)
        axes.set_axis_off()
        viewer = (figure, axes.imshow(frame))
        if plt.get_backend().lower() not in ("agg", "pdf", "ps", "svg", "cairo", "template"):
            plt.show(block=False)
    else:
        viewer[1].set_data(frame)
    viewer[0].canvas.draw_idle()
    viewer[0].canvas.flush_events()
    return viewer


def close_viewer(viewer) -> None:
    """Close what :func:`show_frame` opened; returns None, for ``self._viewer = close_viewer(...)``."""
    if viewer is not None:
        import matplotlib.pyplot as plt

        plt.close(viewer[0])
    return None
