"""A Robobo body in pymunk: differential drive from two wheel commands in -100..100.

The wheels are modelled as in pymunk's top-down tank example: a kinematic control body moves
the way the wheels ask, and a pivot and a gear joint with bounded force drag the robot along.
So a robot pushing a wall stalls instead of passing through it, and a robot pushed by another
is moved only as far as its wheels' grip allows.

Wheel commands are constant over a control step, so a free robot drives a circular arc about
its instantaneous centre of rotation (ICR). The control body is placed at that centre and
spun at the robot's turn rate; the pivot's anchor on it then moves along the arc with the
robot's speed, in the direction of its heading. This needs no Python between physics
substeps. It is re-aimed at the start of every control step, from the robot's actual pose.
"""

from __future__ import annotations

import math

import pymunk

# Robots are aimed and read at every control step. pymunk's Body and PivotJoint properties are
# one-line wrappers of these Chipmunk calls (pymunk 7), behind a typing mixin's __setattr__;
# calling Chipmunk directly does the same work at a third of the cost.
from pymunk._chipmunk_cffi import lib as _cp

from marl_robobo.sim import geometry
from marl_robobo.sim.scenario import DriveSpec

COMMAND_LIMIT = 100  # wheel commands are integers in -100..100, as on the robot
_ARC_LIMIT = 1e4  # m: arcs of a larger radius are driven as straight lines
_MOTION_CACHE = 256  # command pairs remembered per robot

# CoppeliaSim's Robobo motor: steady wheel speed in deg/s for a command v in 0..100.
_COPPELIASIM_CUBIC = (1.646e-6, -2.85e-3, 6.649, 51.14)


def wheel_speed(command: float, drive: DriveSpec) -> float:
    """Rim speed (m/s) of a wheel for a command in -100..100, before the wheel's gain."""
    command = min(max(command, -COMMAND_LIMIT), COMMAND_LIMIT)
    if drive.motor_map == "linear":
        return command / COMMAND_LIMIT * drive.max_speed
    if command == 0:
        return 0.0
    a, b, c, d = _COPPELIASIM_CUBIC
    v = abs(command)
    deg_per_s = ((a * v + b) * v + c) * v + d
    return math.copysign(math.radians(deg_per_s) * geometry.WHEEL_RADIUS, command)


class Robot:
    """One simulated Robobo: its pymunk body, shape and the wheel commands it holds."""

    def __init__(
        self, index: int, name: str, colour: str, role: str, drive: DriveSpec, mass: float,
        dead_zone: float = 0.0, saturation: float = COMMAND_LIMIT,
    ):  # fmt: skip
        self.index, self.name, self.colour, self.role = index, name, colour, role
        self.drive = drive
        self.dead_zone = dead_zone  # command units: a wheel commanded less than this stays still
        self.saturation = saturation  # command units: the largest command a wheel follows
        self.body = pymunk.Body(mass, pymunk.moment_for_poly(mass, geometry.ROBOT_CORNERS.tolist()))
        self.shape = pymunk.Poly(self.body, geometry.ROBOT_CORNERS.tolist())
        self.shape.friction = 0.6
        self.shape.elasticity = 0.0
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.pivot = pymunk.PivotJoint(self.control, self.body, (0, 0), (0, 0))
        self.pivot.max_bias = 0.0  # match velocity only, never pull towards a position
        self.pivot.max_force = drive.max_force
        self.gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        self.gear.max_bias = 0.0
        self.gear.max_force = drive.max_torque
        self._bind()
        self.commands = (0, 0)
        self._motions: dict = {}  # (left, right) -> what _motion() gives for it
        self._straight = True  # whether the control body drives a straight line
        self.forward_speed = 0.0  # m/s the wheels ask for along the heading
        self.turn_rate = 0.0  # rad/s the wheels ask for

    def _bind(self) -> None:
        """Keep Chipmunk's handles of the bodies and the pivot, which ``aim`` and ``pose`` call."""
        self._body_ptr, self._control_ptr, self._pivot_ptr = self.body._body, self.control._body, self.pivot._constraint

    # The handles are C pointers: a copied or unpickled robot takes them from its new bodies.
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("_body_ptr", "_control_ptr", "_pivot_ptr"):
            del state[key]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind()

    def add_to(self, space: pymunk.Space, pose: tuple[float, float, float]) -> None:
        self.body.position = pose[0], pose[1]
        self.body.angle = pose[2]
        self.control.position = self.body.position
        space.add(self.body, self.shape, self.control, self.pivot, self.gear)

    def remove_from(self, space: pymunk.Space) -> None:
        space.remove(self.body, self.shape, self.control, self.pivot, self.gear)

    def set_wheels(self, left: float, right: float) -> None:
        """Hold wheel commands (-100..100 each) until they are set again."""
        key = (left, right)
        motion = self._motions.get(key)
        if motion is None:  # a command pair not seen before; discrete actions repeat a few
            if len(self._motions) >= _MOTION_CACHE:
                self._motions.clear()
            motion = self._motions[key] = self._motion(left, right)
        self.commands, self.forward_speed, self.turn_rate = motion

    def _motion(self, left: float, right: float) -> tuple[tuple[float, float], float, float]:
        """Clipped commands, forward speed (m/s) and turn rate (rad/s) of a command pair."""
        left, right = float(left), float(right)
        if not (math.isfinite(left) and math.isfinite(right)):
            raise ValueError(f"wheel commands must be finite numbers, got {left!r}, {right!r}")
        left = min(max(left, -COMMAND_LIMIT), COMMAND_LIMIT)
        right = min(max(right, -COMMAND_LIMIT), COMMAND_LIMIT)
        driven = [min(max(c, -self.saturation), self.saturation) if abs(c) >= self.dead_zone else 0.0 for c in (left, right)]
        vl = wheel_speed(driven[0], self.drive) * self.drive.left_gain
        vr = wheel_speed(driven[1], self.drive) * self.drive.right_gain
        return (left, right), (vl + vr) / 2.0, (vr - vl) / geometry.WHEEL_SEPARATION

    @property
    def motion(self) -> tuple[tuple[float, float], float, float]:
        """The held commands, forward speed and turn rate, as :meth:`set_wheels` sets them."""
        return self.commands, self.forward_speed, self.turn_rate

    @motion.setter
    def motion(self, motion: tuple[tuple[float, float], float, float]) -> None:
        self.commands, self.forward_speed, self.turn_rate = motion

    def aim(self) -> None:
        """Set the control body moving along the arc the held commands drive from the current pose."""
        control = self._control_ptr
        x, y, heading = self.pose
        # The control body's angle stays 0: its local frame is the world's, up to translation.
        if abs(self.turn_rate) * _ARC_LIMIT > abs(self.forward_speed):
            radius = self.forward_speed / self.turn_rate  # m, positive: centre to the left
            cx, cy = x - radius * math.sin(heading), y + radius * math.cos(heading)
            _cp.cpBodySetPosition(control, (cx, cy))
            if self._straight:
                _cp.cpBodySetVelocity(control, (0.0, 0.0))
                self._straight = False
            _cp.cpPivotJointSetAnchorA(self._pivot_ptr, (x - cx, y - cy))
        else:  # a straight line: the centre of rotation is out of reach
            _cp.cpBodySetPosition(control, (x, y))
            _cp.cpBodySetVelocity(control, (self.forward_speed * math.cos(heading), self.forward_speed * math.sin(heading)))
            _cp.cpPivotJointSetAnchorA(self._pivot_ptr, (0.0, 0.0))
            self._straight = True
        _cp.cpBodySetAngularVelocity(control, self.turn_rate)
        _cp.cpBodySetAngle(control, 0.0)

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, heading) of the wheel axle centre, in m and rad."""
        position = _cp.cpBodyGetPosition(self._body_ptr)
        return position.x, position.y, _cp.cpBodyGetAngle(self._body_ptr)

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """Commanded rim speeds (m/s) of the left and right wheel, gains included."""
        half = self.turn_rate * geometry.WHEEL_SEPARATION / 2.0
        return self.forward_speed - half, self.forward_speed + half
