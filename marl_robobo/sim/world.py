"""The simulated world: a pymunk space holding an arena, obstacles, food and Robobos.

A fresh :class:`pymunk.Space` is built at every :meth:`World.reset`, from the scenario and one
random generator made from the seed; everything that draws (start poses, food, sensor noise)
draws from that generator, so one seed gives one run, bit for bit. A control step holds each
robot's wheel commands for ``physics.control_step`` seconds, in fixed physics substeps.
Collision callbacks only record what touched what; effects (food disappearing) are applied
after each substep.

A reality profile (:mod:`marl_robobo.sim.reality`) perturbs the actuation, the IR readings and
the camera frames as a real robot would; under the nominal profile the world is the plain
simulator, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from marl_robobo.sim import geometry, mapgen, placement, raycast, sensors
from marl_robobo.sim.camera import Camera
from marl_robobo.sim.reality import NOMINAL, RealityEpisode, RealityProfile
from marl_robobo.sim.robot import Robot, wheel_speed
from marl_robobo.sim.scenario import COLOURS, Scenario
from marl_robobo.sim.vision import Blob, BlobDetector

# Collision types, in one place.
ROBOT, WALL, OBSTACLE, FOOD = 1, 2, 3, 4
_KIND_NAMES = {WALL: "wall", OBSTACLE: "obstacle", ROBOT: "robot"}
_SOLID_KINDS = ("wall", "obstacle")
_COLLISION_SLOP = 0.0005  # m of allowed overlap; pymunk's default (0.1) assumes pixel units


@dataclass
class StepEvents:
    """What happened during the last control step."""

    contacts: list[set[str]]  # per robot: kinds it touched at any time ("wall", "obstacle", "robot")
    robot_contacts: set[tuple[int, int]] = field(default_factory=set)  # robot index pairs, low first
    food_eaten: list[tuple[int, int]] = field(default_factory=list)  # (robot index, food index)

    def touched_solid(self, robot: int) -> bool:
        """Whether a robot touched a wall or an obstacle during the step."""
        return not self.contacts[robot].isdisjoint(_SOLID_KINDS)


class IRReading(NamedTuple):
    readings: np.ndarray  # (N, 8) Robobo-like values, sensors in geometry.IR_NAMES order
    distances: np.ndarray  # (N, 8) m to the nearest hit, inf where nothing is in range


class World:
    """A scenario brought to life, under a reality profile (nominal by default). Call
    :meth:`reset` before stepping."""

    def __init__(self, scenario: Scenario, seed: int | None = None, reality: RealityProfile = NOMINAL):
        self.robots: list[Robot] = []
        self.rng = np.random.default_rng(seed)
        self.base_scenario = scenario
        self.set_reality(reality)
        self.time = 0.0
        self.steps = 0
        self.events = StepEvents([])

    def set_reality(self, reality: RealityProfile) -> None:
        """Run under ``reality`` from the next :meth:`reset` on; the scenario's IR response is
        the profile's where it names one."""
        self.reality = reality
        scenario = self.scenario = self._template = reality.scenario_for(self.base_scenario)
        act = reality.actuation
        self._drive = dataclasses.replace(
            scenario.drive, left_gain=scenario.drive.left_gain * act.left_gain, right_gain=scenario.drive.right_gain * act.right_gain
        ) if not reality.is_nominal else scenario.drive  # fmt: skip
        self._check_time_step()
        dt = scenario.physics.dt
        self._latency = round(act.latency / dt)
        self._early = round(act.blocking_early / dt)  # substeps a blocking move ends early
        self._jitter = round(act.period_jitter / dt)  # substeps a control step may last longer or shorter
        if self._latency and self._latency >= self._step_substeps(scenario.physics.substeps):
            raise ValueError(
                f"{reality.source}: actuation.latency: expected a latency shorter than a control step "
                f"({scenario.physics.control_step} s less actuation.blocking_early), got {act.latency} s"
            )
        # Gains, dead zone and saturation are in each robot's motion; only these need a step of their own.
        self._perturbs_steps = bool(self._latency or self._early or act.period_jitter or act.force_std or act.torque_std)
        camera = dataclasses.replace(scenario.camera, tilt_deg=scenario.camera.tilt_deg + reality.camera.tilt_offset_deg)
        if getattr(self, "camera", None) is None or self.camera.spec != camera:
            self.camera = Camera(camera, COLOURS[scenario.arena.floor_colour])

    def _step_substeps(self, substeps: int) -> int:
        """Substeps of a control step once a blocking move's early end is taken off."""
        return max(1, substeps - self._early)

    def _check_time_step(self) -> None:
        sc = self.scenario
        top = abs(wheel_speed(100, sc.drive)) * max(self._drive.left_gain, self._drive.right_gain)
        # The fastest-moving point of a robot is a corner while it spins in place.
        corner_speed = max(top, 2 * top * geometry.ROBOT_RADIUS / geometry.WHEEL_SEPARATION, 1e-9)
        generated = [mapgen.THIN] if sc.generator is not None and (sc.generator.walls or sc.generator.pockets or sc.generator.corridors) else []
        thinnest = min([sc.arena.wall_thickness, *(w.thickness for w in sc.maze), *generated])
        if corner_speed * sc.physics.dt > thinnest / 2:
            raise ValueError(
                f"{sc.source}: physics.dt: expected a time step under {thinnest / 2 / corner_speed:.4f} s, so that "
                f"no part of a robot at top speed ({corner_speed:.2f} m/s at a corner) moves more than half the "
                f"thinnest wall ({thinnest} m) per substep"
            )

    # ------------------------------------------------------------------ building

    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> None:
        """Build a fresh space. With a seed, start a new random generator from it; with ``rng``,
        draw from that generator from now on (an environment passes its own)."""
        if rng is not None:
            self.rng = rng
        elif seed is not None:
            self.rng = np.random.default_rng(seed)
        if self._template.generator is not None:  # a procedural map: a fresh one from the generator
            self.scenario = mapgen.draw_map(self._template, self.rng)
        sc = self.scenario
        self.space = pymunk.Space()
        self.space.collision_slop = _COLLISION_SLOP
        self.space.iterations = 10
        self.time, self.steps = 0.0, 0
        self._dt, self._substeps = sc.physics.dt, sc.physics.substeps
        self._shape_robot: dict[pymunk.Shape, int] = {}
        self._shape_food: dict[pymunk.Shape, int] = {}
        self._food_shapes: list[pymunk.Shape] = []
        scene = self.scene = raycast.Scene()

        def add_polygon(corners: np.ndarray, kind: int, colour: str, height: float) -> None:
            shape = pymunk.Poly(self.space.static_body, corners.tolist())
            shape.collision_type = kind
            shape.friction = 0.6
            self.space.add(shape)
            scene.add_polygon(corners, COLOURS[colour], height)

        arena = sc.arena
        w, length, t = arena.width, arena.length, arena.wall_thickness
        for cx, cy, bw, bl in (
            (-t / 2, length / 2, t, length + 2 * t),
            (w + t / 2, length / 2, t, length + 2 * t),
            (w / 2, -t / 2, w + 2 * t, t),
            (w / 2, length + t / 2, w + 2 * t, t),
        ):
            add_polygon(geometry.box_corners(cx, cy, bw, bl, 0.0), WALL, arena.wall_colour, arena.wall_height)
        for box in sc.boxes:
            add_polygon(geometry.spec_outline(box), OBSTACLE, box.colour, box.height)
        for wall in sc.maze:
            add_polygon(geometry.spec_outline(wall), WALL, wall.colour, wall.height)
        for cyl in sc.cylinders:
            shape = pymunk.Circle(self.space.static_body, cyl.radius, (cyl.x, cyl.y))
            shape.collision_type, shape.friction = OBSTACLE, 0.6
            self.space.add(shape)
            scene.add_circle(cyl.x, cyl.y, cyl.radius, COLOURS[cyl.colour], cyl.height)

        poses = placement.robot_poses(sc, self.rng)
        self.food_positions = placement.food_positions(sc, self.rng, poses)
        self._food_obj = []
        for i, (fx, fy) in enumerate(self.food_positions):
            shape = pymunk.Circle(self.space.static_body, sc.food.radius, (fx, fy))
            shape.collision_type, shape.sensor = FOOD, True
            self.space.add(shape)
            self._shape_food[shape] = i
            self._food_shapes.append(shape)
            food = sc.food
            self._food_obj.append(scene.add_circle(fx, fy, food.radius, COLOURS[food.colour], food.height, food.ir_visible))
        self.food_active = np.ones(len(self.food_positions), dtype=np.bool_)

        self.robots = []
        act = self.reality.actuation
        for i, (spec, pose) in enumerate(zip(sc.robots, poses)):
            robot = Robot(i, spec.name, spec.colour, spec.role, self._drive, sc.physics.robot_mass, act.dead_zone, act.saturation)
            robot.shape.collision_type = ROBOT
            robot.add_to(self.space, pose)
            self._shape_robot[robot.shape] = i
            self.robots.append(robot)
        scene.finish([COLOURS[r.colour] for r in sc.robots], geometry.ROBOT_HEIGHT, geometry.ROBOT_CORNERS)
        # The phone's colour rendering: every surface, the floor and the sky in its colours.
        adjust = self.reality.camera.adjust_colours if self.reality.camera.changes_colours else None
        if adjust is not None:
            scene.obj_colour = adjust(scene.obj_colour)
        self.camera.recolour(adjust)
        self._pose_buffer = np.empty((len(self.robots), 3))

        # Touches are counted as they begin and end, so that no Python runs while a contact
        # merely persists; a step's contacts are those held at its start plus those begun in it.
        self._touching: list[dict[str, int]] = [{} for _ in self.robots]
        self._touching_pairs: dict[tuple[int, int], int] = {}
        self.taken_out: set[int] = set()  # robots lifted out of the arena (take_out)
        for other in (WALL, OBSTACLE):
            self.space.on_collision(ROBOT, other, begin=self._on_touch, separate=self._on_release)
        self.space.on_collision(ROBOT, ROBOT, begin=self._on_robots, separate=self._on_robots_release)
        self.space.on_collision(ROBOT, FOOD, begin=self._on_food)
        self._pending_food: list[tuple[int, int]] = []  # filled by the callback, emptied after each substep
        self.events = StepEvents([set() for _ in self.robots])
        self._fresh_space = True
        self._episode = None
        if not self.reality.is_nominal:
            self._episode = RealityEpisode(self.reality, len(self.robots), self.rng, sensors.max_reading(sc.ir), sc.ir.range)
            self._held_motions = [robot.motion for robot in self.robots]  # what latency holds back
        self._invalidate()

    # ------------------------------------------------------------------ collisions (record only)

    def _on_touch(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        robot_shape, other = arbiter.shapes
        robot, kind = self._shape_robot[robot_shape], _KIND_NAMES[other.collision_type]
        self._touching[robot][kind] = self._touching[robot].get(kind, 0) + 1
        self.events.contacts[robot].add(kind)

    def _on_release(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        if arbiter.is_removal:  # the space is being torn down
            return
        robot_shape, other = arbiter.shapes
        touching, kind = self._touching[self._shape_robot[robot_shape]], _KIND_NAMES[other.collision_type]
        touching[kind] -= 1
        if not touching[kind]:
            del touching[kind]

    def _robot_pair(self, arbiter: pymunk.Arbiter) -> tuple[int, int]:
        a, b = (self._shape_robot[s] for s in arbiter.shapes)
        return min(a, b), max(a, b)

    def _on_robots(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        pair = self._robot_pair(arbiter)
        self._touching_pairs[pair] = self._touching_pairs.get(pair, 0) + 1
        for robot in pair:
            self.events.contacts[robot].add("robot")
        self.events.robot_contacts.add(pair)

    def _on_robots_release(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        if arbiter.is_removal:
            return
        pair = self._robot_pair(arbiter)
        self._touching_pairs[pair] -= 1
        if not self._touching_pairs[pair]:
            del self._touching_pairs[pair]

    def _on_food(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        robot_shape, food_shape = arbiter.shapes
        food = self._shape_food[food_shape]
        if self.food_active[food] and all(f != food for _, f in self._pending_food):
            self._pending_food.append((self._shape_robot[robot_shape], food))

    # ------------------------------------------------------------------ stepping

    def robot(self, name_or_index: str | int) -> Robot:
        if isinstance(name_or_index, str):
            for robot in self.robots:
                if robot.name == name_or_index:
                    return robot
            raise KeyError(f"no robot named {name_or_index!r}; robots are {[r.name for r in self.robots]}")
        return self.robots[name_or_index]

    def set_wheels(self, robot: str | int, left: float, right: float) -> None:
        self.robot(robot).set_wheels(left, right)

    def take_out(self, robot: str | int) -> None:
        """Lift a robot out of the arena until the next :meth:`reset` (a caught prey leaves the
        game): its wheels stop, nothing touches or pushes it, and no IR sensor or camera sees
        it. Its pose stays the last it had. Call it between steps."""
        robot = self.robot(robot)
        if robot.index in self.taken_out:
            return
        robot.set_wheels(0, 0)
        robot.remove_from(self.space)
        self.scene.obj_active[self.scene.robot_obj[robot.index]] = False
        self._touching[robot.index].clear()
        for pair in [pair for pair in self._touching_pairs if robot.index in pair]:
            del self._touching_pairs[pair]
        self.taken_out.add(robot.index)
        self._invalidate()

    def step(self, duration: float | None = None) -> StepEvents:
        """Advance by one control step (or ``duration`` seconds) with the wheel commands held."""
        dt = self._dt
        substeps = self._substeps if duration is None else max(1, round(duration / dt))
        # Released touches are deleted, so what is left is what still touches.
        self.events = StepEvents([set(touching) for touching in self._touching], set(self._touching_pairs))
        if self._episode is not None and self._perturbs_steps:
            return self._step_perturbed(substeps)
        for robot in self.robots:
            robot.aim()
        self._run_substeps(substeps)
        return self._end_step(substeps)

    def _step_perturbed(self, substeps: int) -> StepEvents:
        """A control step under a reality profile: shortened by a blocking move's early end,
        jittered, the new commands late by the latency, the bodies pushed at random."""
        act = self.reality.actuation
        substeps = self._step_substeps(substeps)
        if act.period_jitter:  # a jitter under half a substep draws too (always 0)
            substeps = max(1, substeps + int(self.rng.integers(-self._jitter, self._jitter + 1)))
        new = [robot.motion for robot in self.robots]
        late = min(self._latency, substeps)
        for phase, length in ((self._held_motions, late), (new, substeps - late)):
            if not length:
                continue
            for robot, motion in zip(self.robots, phase):
                robot.motion = motion
                robot.aim()
            self._run_substeps(length)
        for robot, motion in zip(self.robots, new):  # held until set again, whatever the phases ran
            robot.motion = motion
        self._held_motions = new
        if act.force_std or act.torque_std:
            self._slip(substeps)
        return self._end_step(substeps)

    def _run_substeps(self, substeps: int) -> None:
        dt, space = self._dt, self.space
        for _ in range(substeps):
            # pymunk's Space.step wraps Chipmunk's with bookkeeping for bodies added since the
            # last step and for changes made inside callbacks. Only the first step of a fresh
            # space needs it (our callbacks only record, and food is removed between steps), so
            # the others call Chipmunk directly, at half the cost.
            if self._fresh_space:
                space.step(dt)
                self._fresh_space = False
            else:
                _cp.cpSpaceStep(space._space, dt)
            if self._pending_food:
                for robot_index, food in self._pending_food:
                    self._eat(robot_index, food)
                self._pending_food.clear()

    def _slip(self, substeps: int) -> None:
        """Random pushes on every robot whose wheels the step's commands turn, independent in
        each substep: force x, y (N, std ``force_std``) and torque (N m, std
        ``torque_std``). The wheels' grip would cancel a push under the traction limit in this
        rigid model; a real robot's wheels slip while they drive, so each push moves the robot
        by what it moves a free body in a substep (F dt^2 / m). A robot whose commands hold it
        at rest (both wheels stopped, or stalled in the dead zone) is held by its motors and
        not pushed; the step is judged by its own commands, not by a late one's substeps. The
        step's pushes add up to one normal draw with sqrt(substeps) times the std, taken at its
        end; every robot draws, at rest or not, so that one robot's rest changes no other's
        pushes."""
        act, dt2, root = self.reality.actuation, self._dt * self._dt, math.sqrt(substeps)
        force, twist = root * act.force_std, root * act.torque_std
        for robot, (nx, ny, nt) in zip(self.robots, self.rng.standard_normal((len(self.robots), 3)).tolist()):
            if not (robot.forward_speed or robot.turn_rate):  # at rest: the step's commands turn no wheel
                continue
            fx, fy, torque = nx * force, ny * force, nt * twist
            body = robot._body_ptr
            position = _cp.cpBodyGetPosition(body)
            mass, moment = _cp.cpBodyGetMass(body), _cp.cpBodyGetMoment(body)
            _cp.cpBodySetPosition(body, (position.x + fx * dt2 / mass, position.y + fy * dt2 / mass))
            _cp.cpBodySetAngle(body, _cp.cpBodyGetAngle(body) + torque * dt2 / moment)

    def _end_step(self, substeps: int) -> StepEvents:
        self.time += substeps * self._dt
        self.steps += 1
        self._invalidate()
        return self.events

    def _eat(self, robot_index: int, food: int) -> None:
        self.food_active[food] = False
        self.scene.obj_active[self._food_obj[food]] = False
        self.space.remove(self._food_shapes[food])
        self.events.food_eaten.append((robot_index, food))

    # ------------------------------------------------------------------ sensing (cached per step)

    def _invalidate(self) -> None:
        self._poses: np.ndarray | None = None
        self._ir: IRReading | None = None
        self._frames: np.ndarray | None = None

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) x, y, heading of every robot."""
        if self._poses is None:
            poses = self._pose_buffer
            for i, robot in enumerate(self.robots):
                poses[i] = robot.pose
            self._poses = poses.copy()
            self.scene.place_robots(self._poses)
        return self._poses

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) vx, vy (m/s) and angular velocity (rad/s) of every robot's body."""
        return np.array([(*robot.body.velocity, robot.body.angular_velocity) for robot in self.robots], dtype=float)

    def ir(self) -> IRReading:
        """Readings and distances of every robot's eight IR sensors."""
        if self._ir is None:
            spec = self.scenario.ir
            readings, nearest = sensors.ir_readings(self.poses, self.scene, spec)
            if spec.noise_std > 0:
                noisy = readings + self.rng.normal(0.0, spec.noise_std, readings.shape)
                readings = np.clip(noisy, 0.0, sensors.max_reading(spec))
            if self._episode is not None:
                readings = self._episode.ir(readings, nearest, self.time)
            self._ir = IRReading(readings, nearest)
        return self._ir

    def camera_frames(self) -> np.ndarray:
        """(N, H, W, 3) BGR frames of every robot's phone camera, rendered on demand."""
        if self._frames is None:
            frames = self.camera.render(self.poses, self.scene)
            if self._episode is not None:
                frames = self._episode.frames(frames)
            self._frames = frames
        return self._frames

    def camera_frame(self, robot: str | int) -> np.ndarray:
        return self.camera_frames()[self.robot(robot).index]

    def blobs(self, robot: str | int, detector: BlobDetector) -> dict[str, Blob | None]:
        """The largest blob of each of the detector's colours in one robot's camera frame."""
        return detector.detect(self.camera_frame(robot))

    @property
    def food_left(self) -> int:
        return int(self.food_active.sum())
