"""The Robobo simulator: pymunk physics, IR sensing, the phone camera and OpenCV vision.

It imports pymunk, numpy, numba and OpenCV, and no reinforcement-learning API.
"""

from marl_robobo.sim.geometry import IR_NAMES
from marl_robobo.sim.scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario, parse_scenario
from marl_robobo.sim.vision import Blob, BlobDetector
from marl_robobo.sim.world import IRReading, StepEvents, World

__all__ = [
    "IR_NAMES", "Blob", "BlobDetector", "IRReading", "Scenario", "ScenarioError", "StepEvents", "World",
    "builtin_scenarios", "load_scenario", "parse_scenario",
]  # fmt: skip
