"""Scenario files: TOML descriptions of an arena, parsed into frozen, validated records.

A scenario names the arena and its walls, the static obstacles and maze segments, the food,
the robots with their start poses, and the sensor, camera, drive and physics settings. Every
table maps onto one frozen dataclass below; a key the dataclass does not know, a missing key,
a value of the wrong type or out of its range is a :class:`ScenarioError` that names the file,
the key and what was expected.

Lengths are in metres, durations in seconds; angles are written in degrees in the files
(keys ending in ``_deg``) and offered in radians by the records' properties.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal, Union

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file, the key and the expectation."""

    def __init__(self, source: str, key: str, expected: str, got: object = dataclasses.MISSING):
        self.source, self.key, self.expected = source, key, expected
        message = f"{source}: {key}: expected {expected}"
        if got is not dataclasses.MISSING:
            message += f", got {got!r}"
        super().__init__(message)


def _positive(**kw):
    return field(metadata={"min": 0.0, "strict": True}, **kw)


def _non_negative(**kw):
    return field(metadata={"min": 0.0, "strict": False}, **kw)


Colour = tuple[int, int, int]  # BGR, 0..255

COLOURS: dict[str, Colour] = {
    "red": (40, 40, 210),
    "green": (40, 190, 40),
    "blue": (200, 90, 30),
    "yellow": (40, 210, 230),
    "grey": (120, 120, 120),
    "white": (225, 225, 225),
    "black": (30, 30, 30),
    "brown": (40, 80, 140),
}


@dataclass(frozen=True)
class ArenaSpec:
    """The rectangular arena, from (0, 0) to (width, length), closed by walls."""

    width: float = _positive()  # m, along x
    length: float = _positive()  # m, along y
    wall_height: float = _positive(default=0.30)  # m
    wall_thickness: float = _positive(default=0.10)  # m, outside the arena
    wall_colour: str = "white"
    floor_colour: str = "grey"


@dataclass(frozen=True)
class BoxSpec:
    """A static box obstacle centred at (x, y)."""

    x: float  # m
    y: float  # m
    width: float = _positive()  # m, along the box's own x axis
    length: float = _positive()  # m, along the box's own y axis
    angle_deg: float = 0.0
    height: float = _positive(default=0.20)  # m
    colour: str = "blue"

    @property
    def angle(self) -> float:
        return math.radians(self.angle_deg)


@dataclass(frozen=True)
class CylinderSpec:
    """A static cylindrical obstacle centred at (x, y)."""

    x: float  # m
    y: float  # m
    radius: float = _positive()  # m
    height: float = _positive(default=0.20)  # m
    colour: str = "blue"


@dataclass(frozen=True)
class MazeWallSpec:
    """A straight maze wall from (x1, y1) to (x2, y2), built as a thin box."""

    x1: float  # m
    y1: float  # m
    x2: float  # m
    y2: float  # m
    thickness: float = _positive(default=0.05)  # m
    height: float = _positive(default=0.30)  # m
    colour: str = "white"


@dataclass(frozen=True)
class FoodSpec:
    """Green food items, eaten when a robot touches them."""

    count: int = _non_negative(default=0)
    radius: float = _positive(default=0.03)  # m
    height: float = _positive(default=0.06)  # m
    placement: Literal["random"] = "random"
    clearance: float = _non_negative(default=0.03)  # m of free floor around each item
    ir_visible: bool = False  # whether IR sensors see food
    colour: str = "green"


@dataclass(frozen=True)
class PoseSpec:
    """A start pose: position (m) and heading (degrees, 0 = +x, counter-clockwise)."""

    x: float
    y: float
    heading_deg: float = 0.0

    @property
    def heading(self) -> float:
        return math.radians(self.heading_deg)


@dataclass(frozen=True)
class RobotSpec:
    """One Robobo. ``start`` is a pose, or omitted for a random free pose at every reset.

    In predator-prey, ``controller`` says whether a prey learns or is driven by a script
    (the wanderer at ``difficulty`` 1..5, the evasive prey, or a stationary target).
    """

    name: str
    colour: str = "black"
    role: Literal["agent", "predator", "prey"] = "agent"
    start: PoseSpec | None = None
    controller: Literal["learning", "wanderer", "evasive", "stationary"] = "learning"
    difficulty: int = 3


@dataclass(frozen=True)
class IRSpec:
    """The eight IR sensors: range, fan of rays, response model and noise."""

    range: float = _positive(default=0.20)  # m
    fan_rays: int = _positive(default=3)
    fan_deg: float = _non_negative(default=20.0)  # full opening of the fan
    response: Literal["simulation", "hardware"] = "simulation"
    noise_std: float = _non_negative(default=0.0)  # in reading units

    @property
    def fan(self) -> float:
        return math.radians(self.fan_deg)


@dataclass(frozen=True)
class CameraSpec:
    """The phone's forward pinhole camera."""

    width: int = _positive(default=64)  # px
    height: int = _positive(default=48)  # px
    fov_deg: float = _positive(default=60.0)  # horizontal field of view
    tilt_deg: float = 0.0  # pitch, positive looks down towards the floor
    mount_height: float = _positive(default=0.12)  # m above the floor
    mount_x: float = 0.02  # m ahead of the wheel axle
    range: float = _positive(default=4.0)  # m, beyond which nothing is drawn

    @property
    def fov(self) -> float:
        return math.radians(self.fov_deg)

    @property
    def focal(self) -> float:
        """The focal length in pixels: half the width over the tangent of half the field of view."""
        return (self.width / 2.0) / math.tan(self.fov / 2.0)

    @property
    def tilt(self) -> float:
        return math.radians(self.tilt_deg)


@dataclass(frozen=True)
class DriveSpec:
    """Differential drive: how a wheel command in -100..100 becomes a wheel speed."""

    motor_map: Literal["linear", "coppeliasim"] = "linear"
    max_speed: float = _positive(default=0.39)  # m/s of wheel rim at command 100 (linear map)
    left_gain: float = _non_negative(default=1.0)
    right_gain: float = _non_negative(default=1.0)
    max_force: float = _positive(default=6.0)  # N, traction limit of the wheels
    max_torque: float = _positive(default=0.6)  # N m


@dataclass(frozen=True)
class PhysicsSpec:
    """Fixed-step physics: ``control_step`` seconds per action, in substeps of ``dt``."""

    dt: float = _positive(default=1 / 30)  # s
    control_step: float = _positive(default=0.2)  # s
    robot_mass: float = _positive(default=0.5)  # kg

    @property
    def substeps(self) -> int:
        return max(1, round(self.control_step / self.dt))


def bounded_field(default, low: float, high: float | None = None, strict: bool = False):
    """A record field with its bounds, checked when a file is parsed (``strict``: above ``low``)."""
    metadata = {"min": low, "strict": strict}
    if high is not None:
        metadata["max"] = high
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class GeneratorSpec:
    """A procedural map (see :mod:`marl_robobo.sim.mapgen`): how many of each obstacle it asks
    for, their sizes (m), the least gap between obstacles and the map seeds drawn from."""

    seed_start: int = bounded_field(0, 0)  # the first map seed
    maps: int = bounded_field(1_000_000, 1)  # map seeds drawn from: seed_start .. seed_start + maps - 1
    min_gap: float = bounded_field(0.32, 0.2, 2.0)  # m between any two obstacles, and obstacles and walls
    posts: int = bounded_field(0, 0, 100)
    post_radius_min: float = bounded_field(0.03, 0.01, 0.5)
    post_radius_max: float = bounded_field(0.08, 0.01, 0.5)
    crates: int = bounded_field(0, 0, 100)
    crate_min: float = bounded_field(0.10, 0.02, 1.0)  # a side of a crate
    crate_max: float = bounded_field(0.30, 0.02, 1.0)
    walls: int = bounded_field(0, 0, 100)  # thin walls at any angle
    wall_min: float = bounded_field(0.30, 0.05, 5.0)
    wall_max: float = bounded_field(0.80, 0.05, 5.0)
    pockets: int = bounded_field(0, 0, 50)  # two walls meeting in a V
    pocket_arm: float = bounded_field(0.35, 0.1, 2.0)
    pocket_angle_min: float = bounded_field(30.0, 10.0, 150.0)  # degrees between the arms
    pocket_angle_max: float = bounded_field(70.0, 10.0, 150.0)
    corridors: int = bounded_field(0, 0, 20)  # two parallel walls
    corridor_length_min: float = bounded_field(0.6, 0.1, 5.0)
    corridor_length_max: float = bounded_field(1.2, 0.1, 5.0)
    corridor_width: float = bounded_field(0.40, 0.2, 2.0)  # between the two walls, at least min_gap
    attempts: int = bounded_field(300, 1, 100_000)  # draws per obstacle before it is left out

    def check(self, source: str, key: str = "generator") -> None:
        for low, high in (("post_radius_min", "post_radius_max"), ("crate_min", "crate_max"), ("wall_min", "wall_max"),
                          ("pocket_angle_min", "pocket_angle_max"), ("corridor_length_min", "corridor_length_max")):  # fmt: skip
            if getattr(self, low) > getattr(self, high):
                raise ScenarioError(source, f"{key}.{low}", f"at most {key}.{high} ({getattr(self, high):g})", getattr(self, low))
        from marl_robobo.sim.mapgen import HELD_OUT_START

        if self.seed_start < HELD_OUT_START < self.seed_start + self.maps:
            raise ScenarioError(source, f"{key}.maps", f"a range of map seeds that ends by {HELD_OUT_START:,} (the held-out "
                                f"maps start there), from seed_start {self.seed_start}", self.maps)  # fmt: skip
        if self.corridor_width < self.min_gap:
            raise ScenarioError(source, f"{key}.corridor_width", f"at least {key}.min_gap ({self.min_gap:g} m)", self.corridor_width)


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file."""

    name: str
    arena: ArenaSpec
    robots: tuple[RobotSpec, ...]
    description: str = ""
    boxes: tuple[BoxSpec, ...] = ()
    cylinders: tuple[CylinderSpec, ...] = ()
    maze: tuple[MazeWallSpec, ...] = ()
    food: FoodSpec = FoodSpec()
    ir: IRSpec = IRSpec()
    camera: CameraSpec = CameraSpec()
    drive: DriveSpec = DriveSpec()
    physics: PhysicsSpec = PhysicsSpec()
    generator: GeneratorSpec | None = None  # a fresh procedural map at every reset, added to the fixed obstacles
    source: str = field(default="<memory>", compare=False)

    @property
    def is_chase(self) -> bool:
        """Whether a predator and a prey are among its robots."""
        return {"predator", "prey"} <= {robot.role for robot in self.robots}


# --------------------------------------------------------------------------- parsing


def _describe(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        return "an array of strings" if typing.get_args(tp)[0] is str else "an array of tables"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _convert(tp, value, source: str, key: str):
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(args[0], value, source, key)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(source, key, "a number", value)
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(source, key, "an integer", value)
        return value
    if tp in (bool, str):
        if not isinstance(value, tp):
            raise ScenarioError(source, key, _describe(tp), value)
        return value
    if tp is dict:
        if not isinstance(value, dict):
            raise ScenarioError(source, key, "a table", value)
        return value
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ScenarioError(source, key, _describe(tp), value)
        return value
    if origin is tuple:
        (item,) = typing.get_args(tp)[:1]
        if not isinstance(value, list):
            raise ScenarioError(source, key, _describe(tp), value)
        return tuple(_convert(item, v, source, f"{key}[{i}]") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        return parse_record(tp, value, source, key)
    raise TypeError(f"unsupported field type {tp!r}")  # a programming error, not a user one


def parse_record(cls, table, source: str, prefix: str = ""):
    """Build the frozen dataclass ``cls`` from a TOML table, checking every key and value.

    Fields typed float, int, bool, str, Literal, a nested dataclass, a tuple of dataclasses, a
    tuple of strings or dict are understood; ``min`` in a field's metadata bounds it from below
    (``strict`` says whether the bound itself is allowed), ``max`` from above (inclusive).
    """
    if not isinstance(table, dict):
        raise ScenarioError(source, prefix or "<top level>", "a table", table)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    where = (prefix + ".") if prefix else ""
    for key in table:
        if key not in fields:
            raise ScenarioError(source, where + key, "no such key; known keys are " + ", ".join(fields))
    values = {}
    for name, f in fields.items():
        key = where + name
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ScenarioError(source, key, f"{_describe(hints[name])} (the key is missing)")
            continue
        value = _convert(hints[name], table[name], source, key)
        lower, upper = f.metadata.get("min"), f.metadata.get("max")
        too_low = lower is not None and (value <= lower if f.metadata["strict"] else value < lower)
        if too_low or (upper is not None and value > upper):
            bounds = [f"{'>' if f.metadata['strict'] else '>='} {lower:g}"] if lower is not None else []
            bounds += [f"<= {upper:g}"] if upper is not None else []
            raise ScenarioError(source, key, "a value " + " and ".join(bounds), value)
        if name.endswith("colour") and value not in COLOURS:
            raise ScenarioError(source, key, "a colour name: " + ", ".join(COLOURS), value)
        values[name] = value
    return cls(**values)


def _check_geometry(sc: Scenario) -> None:
    from marl_robobo.sim import geometry  # local: geometry imports nothing from here

    src, arena = sc.source, sc.arena
    for key in ("width", "length"):
        size = getattr(arena, key)
        if size > MAX_ARENA:
            raise ScenarioError(src, f"arena.{key}", f"at most {MAX_ARENA:g} m (a lab arena; the coverage grid is 10 cm cells)", size)
        if size < 2 * geometry.ROBOT_RADIUS:
            raise ScenarioError(src, f"arena.{key}", f"at least {2 * geometry.ROBOT_RADIUS:.2f} m, room for a robot to turn", size)
    for i, wall in enumerate(sc.maze):
        if math.hypot(wall.x2 - wall.x1, wall.y2 - wall.y1) < 1e-6:
            raise ScenarioError(src, f"maze[{i}]", "a wall with two different ends", (wall.x1, wall.y1))
    for group in ("boxes", "cylinders", "maze"):
        for i, spec in enumerate(getattr(sc, group)):
            shape = geometry.spec_outline(spec)
            if not geometry.inside_arena(shape, arena.width, arena.length):
                raise ScenarioError(
                    src, f"{group}[{i}]", f"an obstacle fully inside the {arena.width:g} x {arena.length:g} m arena"
                )
    if not sc.robots:
        raise ScenarioError(src, "robots", "at least one robot")
    names = [r.name for r in sc.robots]
    for i, robot in enumerate(sc.robots):
        if robot.name in names[:i]:
            raise ScenarioError(src, f"robots[{i}].name", "a name no other robot has", robot.name)
        if not 1 <= robot.difficulty <= 5:
            raise ScenarioError(src, f"robots[{i}].difficulty", "a wanderer level from 1 to 5", robot.difficulty)
        if robot.controller != "learning" and robot.role != "prey":
            raise ScenarioError(src, f"robots[{i}].controller", "'learning' for a robot that is not a prey", robot.controller)
        if robot.start is not None:
            outline = geometry.robot_outline(robot.start.x, robot.start.y, robot.start.heading)
            if not geometry.inside_arena(outline, arena.width, arena.length) or geometry.hits_obstacle(outline, sc):
                raise ScenarioError(src, f"robots[{i}].start", "a pose where the robot stands free inside the arena")
            for j, other in enumerate(sc.robots[:i]):
                if other.start is not None and geometry.polygons_overlap(
                    outline, geometry.robot_outline(other.start.x, other.start.y, other.start.heading)
                ):
                    raise ScenarioError(src, f"robots[{i}].start", f"a pose clear of robots[{j}] ({other.name}), which stands there")
    food = sc.food
    if food.count and 2 * (food.radius + food.clearance) >= min(arena.width, arena.length):
        raise ScenarioError(src, "food.radius", f"items (with their clearance) that fit in the {arena.width:g} x {arena.length:g} m arena",
                            food.radius)  # fmt: skip
    if sc.physics.dt > sc.physics.control_step:
        raise ScenarioError(src, "physics.dt", "a time step no longer than physics.control_step", sc.physics.dt)
    if sc.ir.response == "simulation" and sc.ir.fan_rays < 1:
        raise ScenarioError(src, "ir.fan_rays", "at least one ray", sc.ir.fan_rays)


def read_toml(text: str, source: str) -> dict:
    """The table of a TOML text; a syntax error is a :class:`ScenarioError` naming the file."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(source, "<file>", "valid TOML", str(err)) from None


def parse_scenario(text: str, source: str = "<memory>") -> Scenario:
    """Parse and validate the TOML text of a scenario."""
    scenario = dataclasses.replace(parse_record(Scenario, read_toml(text, source), source, ""), source=source)
    _check_geometry(scenario)
    placed = scenario
    if scenario.generator is not None:
        from marl_robobo.sim.mapgen import fixed_map

        scenario.generator.check(source)
        placed = fixed_map(scenario, scenario.generator.seed_start)  # the first map must take the robots and food
    if placed.food.count:
        from marl_robobo.sim.placement import check_food_fits

        check_food_fits(placed)
    return scenario


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the library."""
    return builtin_names("")


def builtin_names(folder: str) -> list[str]:
    """Names of the built-in files in ``folder`` of :func:`builtin_dir` ("" for the scenarios,
    "protocols" or "reality"), without their ``.toml``."""
    return sorted(p.name[: -len(".toml")] for p in _builtin_folder(folder).iterdir() if p.name.endswith(".toml"))


def builtin_file(folder: str, name: str):
    """The built-in file ``name`` (without its ``.toml``) in ``folder`` of :func:`builtin_dir`."""
    return _builtin_folder(folder) / f"{name}.toml"


def _builtin_folder(folder: str):
    return builtin_dir() / folder if folder else builtin_dir()


def builtin_dir():
    """The folder of the built-in scenarios (``scenarios/``; protocols in its ``protocols/``)."""
    try:
        return resources.files("marl_robobo.scenarios")
    except ModuleNotFoundError:  # a source checkout that was not installed
        return Path(__file__).resolve().parents[2] / "scenarios"


MAX_ARENA = 50.0  # m along either side


def read_text_file(path: Path, source: str) -> str:
    """The UTF-8 text of a scenario, protocol or profile file; otherwise a ScenarioError naming it."""
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(source, "<file>", "UTF-8 text", f"byte {err.object[err.start]:#x} at offset {err.start}") from None
    except IsADirectoryError:
        raise ScenarioError(source, "<file>", "a file, not a folder") from None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or any scenario file by path; ``NAME#SEED`` is the
    map of one seed of a procedural scenario (see :mod:`marl_robobo.sim.mapgen`)."""
    if isinstance(name_or_path, str) and "#" in name_or_path:
        base, _, seed = name_or_path.rpartition("#")
        if not seed.isdigit():
            raise KeyError(f"expected NAME#SEED, a map seed after the '#', got {name_or_path!r}")
        from marl_robobo.sim.mapgen import fixed_map

        try:
            return fixed_map(load_scenario(base), int(seed))
        except ValueError as err:
            raise KeyError(str(err)) from None
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"no scenario file at {path}")
        return parse_scenario(read_text_file(path, str(path)), str(path))
    candidate = builtin_file("", name_or_path)
    if not candidate.is_file():
        raise KeyError(
            f"no built-in scenario named {str(name_or_path)!r}; choose one of {', '.join(builtin_scenarios())} "
            "or give the path of a .toml file"
        )
    return parse_scenario(candidate.read_text(), f"{name_or_path}.toml")
