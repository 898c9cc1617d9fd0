"""Reality profiles: named, physical perturbations between the nominal simulator and a Robobo.

A profile (a TOML file under ``scenarios/reality/``, parsed and validated like a scenario) says
how a robot differs from the nominal simulator, in three sections:

- ``[actuation]``: a gain per wheel, a command dead zone and saturation, random disturbance
  force and torque on the body in every physics substep while its wheels drive (the robot
  slips by what the pushes move it, added up over the control step; a robot whose commands
  stop or stall both wheels is held by its motors), command latency, control-period
  jitter, and a blocking move that returns early (the real robot reports a timed move done
  about 100 ms before its end, so the next command replaces it that much sooner);
- ``[ir]``: the response curve, a gain and offset per sensor (a common value and a spread drawn
  per episode), noise that grows with distance, the robot's reporting (a reading changes only
  when the sensed value moves by more than ``band`` units, checked every ``status_period``:
  with ``band_scope = "status"``, as the robot does, a status that one reading's move sends
  refreshes all eight; with ``"sensor"``, each reading waits for its own),
  dead and stuck sensors, integer readings; every reading is clipped to the largest the
  response can give;
- ``[camera]``: hue shift, saturation and exposure gain, blur, pixel noise, JPEG compression, a
  frame some control steps old, dropped frames (the last one repeated) and a tilt offset.

``nominal`` (every field at its default) changes nothing, and a world under it draws nothing
more from its generator: it runs bit for bit as the plain simulator. Every draw of a profile
(per-sensor gains, noise, disturbances, jitter, drops) comes from the world's generator.

:class:`RealityRanges` is domain randomization: a range for any numeric field or a list of
choices for any other, one value drawn per episode from a generator the caller passes (an
environment's own), the rest of the profile kept.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numba import njit

from marl_robobo.sim.geometry import IR_NAMES
from marl_robobo.sim.scenario import Scenario, ScenarioError, bounded_field, builtin_file, builtin_names, parse_record, read_text_file, read_toml


@dataclass(frozen=True)
class ActuationReality:
    """How wheel commands become motion on the robot."""

    left_gain: float = bounded_field(1.0, 0.0, 2.0)  # multiplier on the left wheel's speed
    right_gain: float = bounded_field(1.0, 0.0, 2.0)  # multiplier on the right wheel's speed
    dead_zone: float = bounded_field(0.0, 0.0, 100.0)  # command units: a wheel does not turn below this
    saturation: float = bounded_field(100.0, 0.0, 100.0, strict=True)  # command units: commands clip to +-this
    force_std: float = bounded_field(0.0, 0.0, 10.0)  # N, random push on the body per substep and axis while it drives (the wheels slip)
    torque_std: float = bounded_field(0.0, 0.0, 1.0)  # N m, random twist of the body per substep
    latency: float = bounded_field(0.0, 0.0, 1.0)  # s a new command takes effect late (in whole substeps)
    period_jitter: float = bounded_field(0.0, 0.0, 1.0)  # s: a control step lasts up to this longer or shorter
    blocking_early: float = bounded_field(0.0, 0.0, 1.0)  # s a blocking move ends early, its step that much shorter


@dataclass(frozen=True)
class IRReality:
    """How the eight IR readings reach the controller."""

    response: Literal["scenario", "simulation", "hardware"] = "scenario"  # the curve; "scenario" keeps its own
    gain: float = bounded_field(1.0, 0.0, 10.0)  # multiplier on every reading
    gain_spread: float = bounded_field(0.0, 0.0, 1.0)  # relative std of each sensor's gain, drawn per episode
    offset: float = bounded_field(0.0, -1000.0, 1000.0)  # reading units added to every reading
    offset_spread: float = bounded_field(0.0, 0.0, 1000.0)  # reading units, std of each sensor's offset per episode
    noise_near: float = bounded_field(0.0, 0.0, 1.0)  # relative noise std of a reading at contact
    noise_far: float = bounded_field(0.0, 0.0, 1.0)  # relative noise std at the range limit (and with nothing in range)
    noise_abs: float = bounded_field(0.0, 0.0, 1000.0)  # reading units, std of noise added to every reading
    band: float = bounded_field(0.0, 0.0, 1000.0)  # reading units: a reading is updated only when it moves by more
    # "sensor": each reading waits until it moved past the band; "status": the robot's reporting,
    # where one reading's move sends a status that carries (and refreshes) all eight
    band_scope: Literal["sensor", "status"] = "sensor"
    status_period: float = bounded_field(0.0, 0.0, 10.0)  # s between IR statuses; 0: a fresh one every control step
    dead: tuple[str, ...] = ()  # sensors that always read 0
    stuck: tuple[str, ...] = ()  # sensors that hold their first reading of the episode
    dead_probability: float = bounded_field(0.0, 0.0, 1.0)  # chance per sensor and episode that it is dead
    integer: bool = False  # readings are reported as integers, as the robot does


@dataclass(frozen=True)
class CameraReality:
    """How the phone's frames reach the controller."""

    hue_shift: float = bounded_field(0.0, -90.0, 90.0)  # OpenCV hue units (2 degrees each), added modulo 180
    saturation_gain: float = bounded_field(1.0, 0.0, 10.0)  # multiplier on HSV saturation
    exposure_gain: float = bounded_field(1.0, 0.0, 10.0)  # multiplier on HSV value (brightness)
    blur: float = bounded_field(0.0, 0.0, 20.0)  # px, Gaussian blur sigma
    pixel_noise: float = bounded_field(0.0, 0.0, 255.0)  # std of Gaussian noise per pixel and channel, 0..255 scale
    jpeg_quality: int = bounded_field(0, 0, 100)  # 1..100: the frame goes through JPEG at this quality; 0: not
    frame_delay: int = bounded_field(0, 0, 50)  # control steps the delivered frame is old
    drop_probability: float = bounded_field(0.0, 0.0, 1.0)  # chance a frame is lost and the last one repeated
    tilt_offset_deg: float = bounded_field(0.0, -45.0, 45.0)  # degrees added to the camera's tilt

    @property
    def changes_colours(self) -> bool:
        return bool(self.hue_shift) or self.saturation_gain != 1.0 or self.exposure_gain != 1.0

    def adjust_colours(self, bgr) -> np.ndarray:
        """BGR colours (0..255, any leading shape, as floats) with the hue shifted and the
        saturation and value (brightness) scaled in HSV; a value past 255 is left for the
        renderer to saturate. The world renders its objects, floor and sky in these colours:
        on flat-shaded surfaces that is exactly the per-pixel change (hue and saturation do not
        change with shading, and value scales with it), without converting every frame."""
        bgr = np.asarray(bgr, dtype=float)
        value = bgr.max(axis=-1)
        chroma = value - bgr.min(axis=-1)
        b, g, r = np.moveaxis(bgr, -1, 0)
        safe = np.where(chroma > 0, chroma, 1.0)
        hue = np.where(value == r, (g - b) / safe, np.where(value == g, 2.0 + (b - r) / safe, 4.0 + (r - g) / safe))
        hue = np.mod(hue + self.hue_shift / 30.0, 6.0)  # sextants; an OpenCV hue unit is 2 degrees
        saturation = np.minimum(np.where(value > 0, chroma / np.where(value > 0, value, 1.0), 0.0) * self.saturation_gain, 1.0)
        value = value * self.exposure_gain
        # HSV to BGR: each channel is value less chroma times a ramp in hue (blue n=1, green 3, red 5).
        channels = []
        for n in (1.0, 3.0, 5.0):
            k = np.mod(n + hue, 6.0)
            channels.append(value - value * saturation * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0))
        return np.stack(channels, axis=-1)


@dataclass(frozen=True)
class RealityProfile:
    """A whole profile file."""

    name: str = "nominal"
    description: str = ""
    actuation: ActuationReality = ActuationReality()
    ir: IRReality = IRReality()
    camera: CameraReality = CameraReality()
    source: str = field(default="<memory>", compare=False)

    SECTIONS = ("actuation", "ir", "camera")

    @property
    def is_nominal(self) -> bool:
        return all(getattr(self, s) == type(getattr(self, s))() for s in self.SECTIONS)

    def scenario_for(self, scenario: Scenario) -> Scenario:
        """The scenario with this profile's IR response curve in place of its own."""
        if self.ir.response in ("scenario", scenario.ir.response):
            return scenario
        return dataclasses.replace(scenario, ir=dataclasses.replace(scenario.ir, response=self.ir.response))

    def values(self) -> dict[str, object]:
        """Every field as ``section.field``: value."""
        return {f"{s}.{k}": v for s in self.SECTIONS for k, v in dataclasses.asdict(getattr(self, s)).items()}


NOMINAL = RealityProfile()


def _check_profile(profile: RealityProfile) -> None:
    for key in ("dead", "stuck"):
        for i, name in enumerate(getattr(profile.ir, key)):
            if name not in IR_NAMES:
                raise ScenarioError(profile.source, f"ir.{key}[{i}]", "an IR sensor name: " + ", ".join(IR_NAMES), name)


def parse_reality(text: str, source: str = "<memory>") -> RealityProfile:
    """Parse and validate the TOML text of a reality profile."""
    profile = dataclasses.replace(parse_record(RealityProfile, read_toml(text, source), source), source=source)
    _check_profile(profile)
    return profile


def builtin_profiles() -> list[str]:
    """Names of the reality profiles shipped with the library (``scenarios/reality/``)."""
    return builtin_names("reality")


def load_reality(name_or_path: str | Path | RealityProfile | None) -> RealityProfile:
    """A built-in profile by name, a profile file by path, or a profile as it is (None: nominal)."""
    if name_or_path is None:
        return NOMINAL
    if isinstance(name_or_path, RealityProfile):
        return name_or_path
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"no reality profile file at {path}")
        return parse_reality(read_text_file(path, str(path)), str(path))
    candidate = builtin_file("reality", name_or_path)
    if not candidate.is_file():
        raise KeyError(
            f"no built-in reality profile named {str(name_or_path)!r}; choose one of {', '.join(builtin_profiles())} "
            "or give the path of a .toml file"
        )
    return parse_reality(candidate.read_text(), f"reality/{name_or_path}.toml")


# --------------------------------------------------------------------------- randomization


@dataclass(frozen=True)
class RealityRanges:
    """Domain randomization over a profile's fields: a range ``[low, high]`` for a numeric field,
    a list of choices for any other (the IR response curve, integer readings).

    :meth:`draw` takes one value of each, uniformly (integers inclusive of both ends, each
    choice alike), in the order of the keys' names, from the generator it is given.
    """

    entries: tuple[tuple[str, str, tuple], ...] = ()  # (section.field, "range" or "choice", values)

    @classmethod
    def parse(cls, table: dict, source: str = "<memory>", prefix: str = "ranges") -> "RealityRanges":
        """From a TOML-like table ``{section: {field: [low, high] or [choice, ...]}}``, every key
        and value checked against the field it randomizes."""
        if not isinstance(table, dict):
            raise ScenarioError(source, prefix, "a table of sections (actuation, ir, camera)", table)
        hints = typing.get_type_hints(RealityProfile)
        out = []
        for section, fields_ in table.items():
            if section not in RealityProfile.SECTIONS:
                raise ScenarioError(source, f"{prefix}.{section}", "a section: " + ", ".join(RealityProfile.SECTIONS))
            record = hints[section]
            types = {f.name: typing.get_type_hints(record)[f.name] for f in dataclasses.fields(record)}
            drawable = {name for name, tp in types.items() if typing.get_origin(tp) is not tuple}
            if not isinstance(fields_, dict):
                raise ScenarioError(source, f"{prefix}.{section}", "a table of [low, high] pairs or lists of choices", fields_)
            for name, values in fields_.items():
                key = f"{prefix}.{section}.{name}"
                if name not in drawable:
                    raise ScenarioError(source, key, "a field of the section: " + ", ".join(sorted(drawable)))
                checked = [getattr(parse_record(record, {name: v}, source, f"{prefix}.{section}"), name)
                           for v in (values if isinstance(values, (list, tuple)) else [])]  # fmt: skip
                if types[name] in (int, float):
                    if len(checked) != 2:
                        raise ScenarioError(source, key, "a [low, high] pair", values)
                    if checked[0] > checked[1]:
                        raise ScenarioError(source, key, "low <= high", values)
                    out.append((f"{section}.{name}", "range", tuple(checked)))
                else:
                    if not checked:
                        raise ScenarioError(source, key, "a list of choices", values)
                    out.append((f"{section}.{name}", "choice", tuple(dict.fromkeys(checked))))
        return cls(tuple(sorted(out)))

    def __bool__(self) -> bool:
        return bool(self.entries)

    def draw(self, base: RealityProfile, rng: np.random.Generator) -> tuple[RealityProfile, dict[str, object]]:
        """``base`` with one value drawn for every entry, and the drawn values by key."""
        drawn: dict[str, object] = {}
        for key, kind, values in self.entries:
            if kind == "choice":
                drawn[key] = values[int(rng.integers(len(values)))]
            elif isinstance(values[0], int):
                drawn[key] = int(rng.integers(values[0], values[1] + 1))
            else:
                drawn[key] = float(rng.uniform(*values))
        return with_values(base, drawn), drawn

    def position(self, base: RealityProfile, profile: RealityProfile) -> str:
        """Where ``profile`` lies against what training under these ranges around ``base`` saw:
        ``"centre"`` (every ranged value at its range's centre and every other equal to the
        base's), ``"inside"`` (within every range and among every field's choices), or
        ``"outside"``."""
        entries = {key: (kind, values) for key, kind, values in self.entries}
        at_centre = True
        for key, value in profile.values().items():
            if key not in entries:
                if value != base.values()[key]:
                    return "outside"
                continue
            kind, values = entries[key]
            if kind == "choice":
                if value not in values:
                    return "outside"
                at_centre &= len(values) == 1
            else:
                low, high = values
                if not low <= value <= high:
                    return "outside"
                at_centre &= math.isclose(value, (low + high) / 2)
        return "centre" if at_centre else "inside"


def with_values(profile: RealityProfile, values: dict[str, object]) -> RealityProfile:
    """The profile with some ``section.field`` values replaced."""
    sections: dict[str, dict] = {}
    for key, value in values.items():
        section, name = key.split(".", 1)
        sections.setdefault(section, {})[name] = value
    return dataclasses.replace(profile, **{s: dataclasses.replace(getattr(profile, s), **v) for s, v in sections.items()})


# --------------------------------------------------------------------------- one episode of a profile

class NoiseBank:
    """Gaussian pixel noise of std ``std`` (0..255 scale) on uint8 frames, drawn from ``rng``
    into a bank of ``size`` noise frames at the first frame, one of them picked at random for
    each frame: fresh-looking noise at the cost of two saturating adds."""

    def __init__(self, std: float, rng: np.random.Generator, size: int = 16):
        self.std, self.rng, self.size = std, rng, size
        self._bank: list[tuple[np.ndarray, np.ndarray]] | None = None

    def draw(self, shape: tuple[int, ...]) -> None:
        """Draw the bank for frames of ``shape`` now (a large one takes a moment)."""
        self._bank = [_split_noise(self.std * self.rng.standard_normal(shape)) for _ in range(self.size)]

    def add(self, frame: np.ndarray) -> np.ndarray:
        """The frame with noise added, saturated to 0..255."""
        if self._bank is None:
            self.draw(frame.shape)
        up, down = self._bank[int(self.rng.integers(self.size))]
        return cv2.subtract(cv2.add(frame, up), down)


def _split_noise(noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed noise as the two uint8 frames to add and to subtract (OpenCV saturates both)."""
    rounded = np.rint(np.clip(noise, -255, 255))
    return np.maximum(rounded, 0).astype(np.uint8), np.maximum(-rounded, 0).astype(np.uint8)


@njit(cache=True)
def _sensed_ir(
    readings, nearest, gain, offset, normals, noise_near, noise_far, noise_abs, ir_range, dead, stuck, any_stuck,
    first, first_set, max_reading, integer, out,
):  # fmt: skip
    """The perturbed readings, before the robot's reporting, into ``out``: each sensor's gain
    and offset, relative noise growing with distance (``normals[0]``), absolute noise (the last
    of ``normals``), dead sensors at 0, stuck ones at ``first`` (filled here when not
    ``first_set``), clipped to the largest reading and rounded when ``integer``."""
    relative = noise_near != 0.0 or noise_far != 0.0
    last = normals.shape[0] - 1
    for i in range(readings.shape[0]):
        for j in range(readings.shape[1]):
            value = readings[i, j] * gain[i, j] + offset[i, j]
            if relative:
                reach = min((nearest[i, j] if math.isfinite(nearest[i, j]) else ir_range) / ir_range, 1.0)
                value = value * (1.0 + (noise_near + (noise_far - noise_near) * reach) * normals[0, i, j])
            if noise_abs != 0.0:
                value = value + noise_abs * normals[last, i, j]
            if dead[i, j]:
                value = 0.0
            if any_stuck:
                if not first_set:
                    first[i, j] = value
                if stuck[i, j]:
                    value = first[i, j]
            value = min(max(value, 0.0), max_reading)
            out[i, j] = np.rint(value) if integer else value


@njit(cache=True)
def _hold_moved(values, held, band, whole):
    """Sample and hold: a held reading takes the new value only when it moved by more than
    ``band``; with ``whole``, as the robot reports, all of a robot's held readings take theirs
    when any one of them did (the status that move sends carries them all)."""
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            if abs(values[i, j] - held[i, j]) > band:
                if whole:
                    held[i, :] = values[i, :]
                    break
                held[i, j] = values[i, j]


class IRReporting:
    """The robot's IR reporting: a status every ``status_period`` s (0: at every reading), in
    which a sensor's reported value takes its sensed value only when a reading moved by more
    than ``band`` units since it was last reported: with ``scope`` ``"status"`` any of the
    robot's eight (then all eight take theirs, as the robot's status carries them all), with
    ``"sensor"`` the sensor's own. The first status reports every reading."""

    def __init__(self, band: float, status_period: float, scope: str = "sensor"):
        if scope not in ("sensor", "status"):
            raise ValueError(f"the IR band's scope is 'sensor' or 'status', got {scope!r}")
        self.band, self.status_period = band, status_period
        self._whole = scope == "status"
        self._held: np.ndarray | None = None
        self._next_status = 0.0

    def __bool__(self) -> bool:
        return bool(self.band or self.status_period)

    def report(self, values: np.ndarray, time: float) -> np.ndarray:
        """What the robots report at ``time`` (s), from what their sensors sense then (an
        ``(N, 8)`` array, which the reporting keeps where it reports it)."""
        status = time + 1e-9 >= self._next_status
        if self._held is None:
            self._held = values
        elif status:
            _hold_moved(values, self._held, self.band, self._whole)
        if self.status_period and status:
            self._next_status = (math.floor(time / self.status_period + 1e-9) + 1) * self.status_period
        return self._held.copy()


class RealityEpisode:
    """A profile brought to one episode of a world: the per-episode draws (sensor gains,
    offsets, dead sensors) and the state the robot's reporting keeps (held IR readings, the
    frame history). Made by :class:`~marl_robobo.sim.world.World` at every reset."""

    def __init__(self, profile: RealityProfile, n_robots: int, rng: np.random.Generator, max_reading: float, ir_range: float):
        self.profile, self.rng, self.max_reading, self.ir_range = profile, rng, max_reading, ir_range
        ir, shape = profile.ir, (n_robots, len(IR_NAMES))
        self.ir_gain = ir.gain * (1.0 + ir.gain_spread * rng.standard_normal(shape)) if ir.gain_spread else np.full(shape, ir.gain)
        self.ir_gain = np.maximum(self.ir_gain, 0.0)
        self.ir_offset = ir.offset + (ir.offset_spread * rng.standard_normal(shape) if ir.offset_spread else np.zeros(shape))
        self.dead = np.zeros(shape, dtype=bool)
        self.dead[:, [IR_NAMES.index(n) for n in ir.dead]] = True
        if ir.dead_probability:
            self.dead |= rng.random(shape) < ir.dead_probability
        self.stuck = np.zeros(shape, dtype=bool)
        self.stuck[:, [IR_NAMES.index(n) for n in ir.stuck]] = True
        self._any_stuck = bool(self.stuck.any())
        self._no_normals = np.zeros((1, *shape))  # stands in for draws a profile does not make
        self._first_ir: np.ndarray | None = None
        self._reporting = IRReporting(ir.band, ir.status_period, ir.band_scope)
        self._frames: list[deque] = [deque(maxlen=profile.camera.frame_delay + 1) for _ in range(n_robots)]
        self._delivered: list[np.ndarray | None] = [None] * n_robots
        self._noise = NoiseBank(profile.camera.pixel_noise, rng)  # the episode's noise frames
        # Sections that change nothing here pass their data through (the response curve is the
        # world's; the colours and the tilt are in the world's rendering).
        self._perturbs_ir = dataclasses.replace(ir, response="scenario") != IRReality()
        cam = profile.camera
        self._perturbs_frames = bool(cam.blur or cam.pixel_noise or cam.jpeg_quality or cam.frame_delay or cam.drop_probability)

    # ------------------------------------------------------------------ IR

    def ir(self, readings: np.ndarray, nearest: np.ndarray, time: float) -> np.ndarray:
        """What the robots report, from the readings the response curve gives at ``time`` (s)."""
        if not self._perturbs_ir:
            return readings
        ir = self.profile.ir
        terms = bool(ir.noise_near or ir.noise_far) + bool(ir.noise_abs)
        normals = self.rng.standard_normal((terms, *readings.shape)) if terms else self._no_normals
        if self._any_stuck and self._first_ir is None:
            self._first_ir = np.empty_like(readings)
            first_set = False
        else:
            first_set = True
        first = self._first_ir if self._first_ir is not None else self._no_normals[0]
        values = np.empty_like(readings)
        _sensed_ir(
            readings, nearest, self.ir_gain, self.ir_offset, normals, ir.noise_near, ir.noise_far, ir.noise_abs,
            self.ir_range, self.dead, self.stuck, self._any_stuck, first, first_set, self.max_reading, ir.integer, values,
        )  # fmt: skip
        return self._reporting.report(values, time) if self._reporting else values

    # ------------------------------------------------------------------ camera

    def frames(self, frames: np.ndarray) -> np.ndarray:
        """What the robots' phones deliver, from the rendered frames of this control step."""
        if not self._perturbs_frames:
            return frames
        cam, rng = self.profile.camera, self.rng
        out = np.empty_like(frames)
        for i, frame in enumerate(frames):
            frame = self._degrade(frame)
            history = self._frames[i]
            history.append(frame)
            delivered = history[0]  # frame_delay steps old once the history is full
            if self._delivered[i] is not None and cam.drop_probability and rng.random() < cam.drop_probability:
                delivered = self._delivered[i]
            self._delivered[i] = delivered
            out[i] = delivered
        return out

    def _degrade(self, frame: np.ndarray) -> np.ndarray:
        cam = self.profile.camera
        if cam.blur:
            frame = cv2.GaussianBlur(frame, (0, 0), cam.blur)
        if cam.pixel_noise:
            frame = self._noise.add(frame)
        if cam.jpeg_quality:
            frame = jpeg_round_trip(frame, cam.jpeg_quality)
        return frame


def jpeg_round_trip(frame: np.ndarray, quality: int) -> np.ndarray:
    """A BGR frame encoded as JPEG at ``quality`` (1..100) and decoded again, as OpenCV does both."""
    ok, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return cv2.imdecode(data, cv2.IMREAD_COLOR)
