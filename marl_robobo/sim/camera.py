"""The phone's forward pinhole camera: real first-person BGR frames of the world."""

from __future__ import annotations

import math

import numpy as np

from marl_robobo.sim.raycast import Scene, background_image, render_cameras
from marl_robobo.sim.scenario import CameraSpec

SKY = (235, 225, 215)  # BGR, what shows above the walls


class Camera:
    """Renders every robot's frame in one pass (see :func:`raycast.render_cameras`)."""

    def __init__(self, spec: CameraSpec, floor_colour):
        self.spec = spec
        self.focal = (spec.width / 2.0) / math.tan(spec.fov / 2.0)  # px
        # Column centres, left to right; angles are positive to the robot's left.
        self.column_angles = np.arctan(((spec.width / 2.0) - (np.arange(spec.width) + 0.5)) / self.focal)
        self.floor_colour = floor_colour
        self.background = self.nominal_background = self._background(floor_colour, SKY)

    def _background(self, floor, sky) -> np.ndarray:
        spec = self.spec
        return background_image(spec.width, spec.height, self.focal, spec.tilt, spec.mount_height, floor, sky)

    def recolour(self, adjust=None) -> None:
        """Render the floor and sky through ``adjust`` (BGR colours to BGR colours, as a
        reality profile's camera changes them), or as they are when it is None."""
        self.background = self.nominal_background if adjust is None else self._background(adjust(self.floor_colour), adjust(SKY))

    def render(self, poses: np.ndarray, scene: Scene) -> np.ndarray:
        """(N, H, W, 3) uint8 BGR frames, one per pose."""
        spec = self.spec
        frames = np.empty((len(poses), spec.height, spec.width, 3), dtype=np.uint8)
        render_cameras(
            poses, scene.robot_obj, spec.mount_x, spec.mount_height, spec.tilt, self.focal, spec.range,
            self.column_angles, self.background, scene.edges, scene.edge_obj, scene.circles, scene.circle_obj,
            scene.obj_colour, scene.obj_height, scene.obj_active, frames,
        )  # fmt: skip
        return frames
