"""IR response models: from distances along the rays of a fan to a Robobo-like reading.

Two models:

- ``simulation``: what the CoppeliaSim and Gazebo Robobo models report, a sum over the fan's
  rays of ``0.1288 * d ** -1.7887`` (d in metres) for every ray that hits within range.
- ``hardware``: a curve fitted to readings of a real Robobo (``data/FrontC_readings_*.txt``,
  a public data set): each sensor's idle floor plus ``a * d ** -b`` of the nearest hit, rounded
  to an integer as the robot reports it.
"""

from __future__ import annotations

import ast
import functools
import math
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numba import njit

from marl_robobo.sim.geometry import IR_NAMES, IR_SENSORS
from marl_robobo.sim.raycast import cast_ir

SIM_GAIN = 0.1288
SIM_EXPONENT = 1.7887
MIN_DISTANCE = 0.01  # m: closer hits read as this, which keeps the response finite
COPPELIASIM_RAYS = 16  # rays in the CoppeliaSim proximity sensor that produced the data set


def read_reference(name: str) -> np.ndarray:
    """One of the shipped IR data files as an (n, 8) array, sensors in IR_NAMES order."""
    text = resources.files("marl_robobo.sim").joinpath("data", name).read_text()
    return np.array([ast.literal_eval(line) for line in text.splitlines() if line.strip()], dtype=float)


@dataclass(frozen=True)
class HardwareCurve:
    """reading = floor[sensor] + gain * d ** -exponent, the fit to a real robot's readings.

    Readings saturate at ``peak``, the largest value in the hardware recordings (contact).
    """

    floor: np.ndarray  # (8,) idle readings, no obstacle in range
    gain: float
    exponent: float
    peak: float

    @functools.cached_property
    def floor_values(self) -> tuple[float, ...]:
        return tuple(float(f) for f in self.floor)

    def __call__(self, nearest: np.ndarray) -> np.ndarray:
        """Readings (N, 8) of the nearest hits (N, 8, m; inf where nothing is in range)."""
        out = np.empty_like(nearest)
        _hardware_readings(nearest, self.floor, self.gain, self.exponent, self.peak, MIN_DISTANCE, out)
        return out


@njit(cache=True)
def _hardware_readings(nearest, floor, gain, exponent, peak, min_distance, out):
    for i in range(nearest.shape[0]):
        for j in range(nearest.shape[1]):
            excess = gain * max(nearest[i, j], min_distance) ** -exponent if math.isfinite(nearest[i, j]) else 0.0
            out[i, j] = np.rint(min(floor[j] + excess, peak))


def simulated_equivalent(readings, rays: int = 3) -> list[float]:
    """Eight hardware readings as the simulated ``rays``-ray response would read the distances
    they stand for (a flat surface straight ahead, every ray hitting): what keeps a threshold
    chosen in simulation at the same distance on the hardware curve. A reading at or under its
    sensor's idle floor stands for nothing in range (0).

    The distance of a reading is ``(excess / gain) ** (-1 / exponent)``, so the simulated
    reading is ``rays * SIM_GAIN * (excess / gain) ** (SIM_EXPONENT / exponent)``, capped where
    the distance reaches MIN_DISTANCE. Plain Python: for eight numbers it beats NumPy."""
    curve = hardware_curve()
    scale, power, top = rays * SIM_GAIN, SIM_EXPONENT / curve.exponent, MIN_DISTANCE**-SIM_EXPONENT
    return [
        scale * min((excess / curve.gain) ** power, top) if excess > 0 else 0.0
        for excess in (float(r) - f for r, f in zip(readings, curve.floor_values))
    ]


@functools.cache
def hardware_curve() -> HardwareCurve:
    """Fit the hardware response to the paired approach recordings of FrontC.

    The simulated recording gives the distance of each line (inverting the CoppeliaSim
    response, all 16 rays on a head-on wall); the hardware recording gives the reading at
    that distance. Lines whose hardware reading stands clear of the idle floor are fitted in
    log-log space.
    """
    sim = read_reference("FrontC_readings_simulation.txt")[:, IR_NAMES.index("FrontC")]
    hw_all = read_reference("FrontC_readings_hardware.txt")
    hw = hw_all[:, IR_NAMES.index("FrontC")]
    floor = hw_all[0].copy()
    seen = sim > 1.0
    distance = (sim[seen] / (COPPELIASIM_RAYS * SIM_GAIN)) ** (-1.0 / SIM_EXPONENT)
    excess = hw[seen] - floor[IR_NAMES.index("FrontC")]
    usable = excess > 5.0
    slope, intercept = np.polyfit(np.log(distance[usable]), np.log(excess[usable]), 1)
    peak = max(hw_all.max(), read_reference("BackC_readings_hardware.txt").max())
    return HardwareCurve(floor=floor, gain=float(np.exp(intercept)), exponent=float(-slope), peak=float(peak))


def ir_readings(poses: np.ndarray, scene, spec) -> tuple[np.ndarray, np.ndarray]:
    """Readings (N, 8) and nearest distances (N, 8, m; inf where nothing is in range).

    ``scene`` holds the ray-casting arrays of a world (see :mod:`marl_robobo.sim.raycast`);
    ``spec`` is the scenario's IR record.
    """
    n = poses.shape[0]
    readings, nearest = np.empty((n, len(IR_SENSORS))), np.empty((n, len(IR_SENSORS)))
    cast_ir(
        poses, scene.robot_obj, IR_POSES, fan_offsets(spec), spec.range, SIM_GAIN, SIM_EXPONENT, MIN_DISTANCE,
        scene.edges, scene.edge_obj, scene.circles, scene.circle_obj, scene.obj_ir, scene.obj_active, readings, nearest,
    )  # fmt: skip
    if spec.response == "hardware":
        readings = hardware_curve()(nearest)
    return readings, nearest


def max_reading(spec) -> float:
    """The largest reading an IR sensor can give under the IR record's response model."""
    if spec.response == "hardware":
        return hardware_curve().peak
    return spec.fan_rays * SIM_GAIN * MIN_DISTANCE**-SIM_EXPONENT


@functools.cache
def fan_offsets(spec) -> np.ndarray:
    """Ray directions of a sensor's fan, relative to its axis."""
    return np.linspace(-spec.fan / 2, spec.fan / 2, spec.fan_rays) if spec.fan_rays > 1 else np.zeros(1)


#: x, y, yaw of each sensor in the robot frame.
IR_POSES = np.array([[s.x, s.y, s.yaw] for s in IR_SENSORS])
