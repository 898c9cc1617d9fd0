"""What the Gymnasium and PettingZoo environments share: option checks, the default IR state
settings of a scenario, and the feature-vector observation."""

from __future__ import annotations

import numpy as np

from marl_robobo.sim.geometry import IR_NAMES
from marl_robobo.sim.scenario import Scenario
from marl_robobo.sim.sensors import MIN_DISTANCE, SIM_EXPONENT, SIM_GAIN, hardware_curve
from marl_robobo.sim.vision import Blob
from marl_robobo.tasks.perception import IRStates

OBSERVATION_MODES = ("discrete", "features")


def check_modes(observation: str, render_mode: str | None, render_modes: list[str]) -> None:
    if observation not in OBSERVATION_MODES:
        raise ValueError(f"observation must be 'discrete' or 'features', got {observation!r}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"render_mode must be one of {render_modes} or None, got {render_mode!r}")


def max_reading(scenario: Scenario) -> float:
    """The largest reading an IR sensor can give under the scenario's response model."""
    ir = scenario.ir
    if ir.response == "hardware":
        return hardware_curve().peak
    return ir.fan_rays * SIM_GAIN * MIN_DISTANCE**-SIM_EXPONENT


def ir_states(scenario: Scenario, threshold: float | None, priority: str = "front") -> IRStates:
    """IR state settings; the default threshold suits the scenario's IR response model."""
    if scenario.ir.response == "hardware":
        curve = hardware_curve()
        return IRStates(threshold=150.0 if threshold is None else threshold, near_max=0.9 * curve.peak, priority=priority)
    return IRStates(priority=priority) if threshold is None else IRStates(threshold=threshold, priority=priority)


def feature_space_high(scenario: Scenario, with_blob: bool) -> np.ndarray:
    """Upper bounds of the feature vector: eight IR readings, then four blob features."""
    return np.concatenate((np.full(len(IR_NAMES), max_reading(scenario)), np.ones(4 if with_blob else 0))).astype(np.float32)


def features(readings: np.ndarray, blob: Blob | None, with_blob: bool, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The feature vector: the eight readings, then whether the blob is seen, its centroid x and
    y (shares of the frame) and its area share."""
    values = list(readings)
    if with_blob:
        values += [1.0, blob.x, blob.cy / blob.frame_height, blob.area_fraction] if blob else [0.0, 0.0, 0.0, 0.0]
    return np.clip(np.array(values, dtype=np.float32), low, high)
