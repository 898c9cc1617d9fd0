"""A fake Robobo: the robot's remote protocol served by a simulated world, for tests and dry runs.

:class:`FakeRobobo` is an asyncio WebSocket server (the ``websockets`` package) that answers as
the Robobo app does (see :mod:`marl_robobo.robot.wire`): the ``PASSWORD:`` handshake, MOVE and
MOVE-BLOCKING (UNLOCK-MOVE 100 ms before the move ends), RESET-WHEELS, SET-SENSOR-FREQUENCY, IRS
statuses at the status period, sent only when some reading moved by more than 15 (then all
eight), WHEELS statuses, and the JPEG video stream after START-STREAM. A world under a reality
profile (``robobo_hardware`` by default) drives it, on a real-time clock or ``speed`` times
faster. The profile's timing and reporting fields (latency, jitter, blocking moves, IR band and
status period, frame delay, JPEG) are left out there: the server's own clock, the link and the
protocol provide them for the robot the wire drives (the other robots of a chase read their IR
through the profile's reporting, as in the environment). With ``frame_size`` or ``fov_deg`` the
frames are the phone's own shape (a Robobo's are 480 x 640 portrait) and field of view, a true
pinhole's as a phone's are (:class:`~marl_robobo.sim.camera.PhoneCamera`: a phone that looks
down shows the floor narrower than the simulated camera does), with the profile's colours, tilt,
blur and pixel noise, each scaled to the frame: the noise, given per simulated pixel, is that
many times stronger per phone pixel as a simulated pixel spans phone pixels across, so that it
averages down to the profile's over a simulated pixel's area.

The wire drives one robot of the scenario (its first unless told another). In a predator-prey
scenario the others run, each control step on what it senses, as the environment drives them:
a scripted prey its script (it wanders or flees), a learning robot the table given for it
(greedily; a co-trained opponent), or it stands still. A predator touching a prey is a capture:
a captured prey leaves the arena, as in the environment (the driven robot, caught, stays and goes
where the wire drives it), and :attr:`FakeRobobo.captured_at` records the captures the driven
robot makes or suffers.

Faults can be injected: the link dropped after some seconds (the server then stops listening,
as a robot gone from the network), IR statuses or frames stopped, every reply delayed.

It binds to 127.0.0.1 on free ports by default, runs in a thread of its own, and stops with
:meth:`stop` (or at the end of a ``with`` block).
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import random
import socket
import threading
import time
from dataclasses import dataclass

import cv2
import numpy as np

from marl_robobo.envs.common import ir_states
from marl_robobo.learning import QTable
from marl_robobo.robot import wire
from marl_robobo.robot.controller import TableController
from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.camera import PhoneCamera
from marl_robobo.sim.reality import IRReporting, NoiseBank, load_reality
from marl_robobo.sim.scenario import Scenario
from marl_robobo.tasks.controllers import scripted
from marl_robobo.tasks.predator_prey import Chase


@dataclass(frozen=True)
class Faults:
    """Faults to inject, in seconds of wall clock after the first client connects."""

    drop_after: float | None = None  # close every link and stop listening
    stop_irs_after: float | None = None  # send no more IRS statuses
    stop_frames_after: float | None = None  # send no more video frames
    reply_delay: float = 0.0  # s each command waits before it takes effect


def _pair_free(host: str, port: int) -> bool:
    try:
        with socket.socket() as a, socket.socket() as b:
            a.bind((host, port))
            b.bind((host, port + wire.VIDEO_OFFSET))
        return True
    except OSError:
        return False


def free_port_pair(host: str = "127.0.0.1") -> int:
    """A port P such that P and P + 1 are both free (control and video)."""
    for _ in range(100):
        with socket.socket() as probe:
            probe.bind((host, 0))
            port = probe.getsockname()[1]
        if _pair_free(host, port):
            return port
    raise OSError("no two consecutive free ports found")


def free_robot_id(host: str = "127.0.0.1", first: int | None = None) -> int:
    """A robot id whose two ports (40404 + 10 k and the next) are free: clients that compute
    the port from the id, as robobopy does, can then reach a fake robot. The search starts at
    ``first`` (None: an id drawn from the operating system's randomness, so that processes
    starting fake robots at once seldom pick the same) and wraps round ids 1 to 2499."""
    ids = range(1, 2500)
    start = random.SystemRandom().randrange(len(ids)) if first is None else ids.index(first)
    for robot_id in (ids[(start + k) % len(ids)] for k in range(len(ids))):
        if _pair_free(host, wire.control_port(robot_id)):
            return robot_id
    raise OSError("no free robot id found")


def learning_robots(scenario: Scenario, driven: int) -> dict[str, int]:
    """The learning robots of a chase scenario but the ``driven`` one: index by name."""
    return {spec.name: i for i, spec in enumerate(scenario.robots) if spec.role != "agent" and spec.controller == "learning" and i != driven}


def fake_opponents(tables: dict[str, QTable], scenario: Scenario, driven: int) -> dict[str, QTable]:
    """Of a co-training run's other ``tables`` (by agent name), those that drive a learning
    robot of ``scenario`` of that name other than the ``driven`` one, as on the fake robot
    (the others are left out: a scripted robot keeps its script)."""
    learning = learning_robots(scenario, driven)
    return {name: table for name, table in tables.items() if name in learning}


def check_tables(scenario: Scenario, driven: int, tables: dict[str, QTable]) -> None:
    """Each of ``tables`` names a learning robot of the chase other than the ``driven`` one,
    and is a table of that robot's role; else a ValueError."""
    learning = learning_robots(scenario, driven)
    for name, table in tables.items():
        if name not in learning:
            raise ValueError(f"a table drives another learning robot of a chase: {name!r} is not one in {scenario.name} "
                             f"(those are {', '.join(learning) or 'none'})")  # fmt: skip
        role = scenario.robots[learning[name]].role
        if table.task != f"predator_prey.{role}":
            raise ValueError(f"the table for {name!r} is for {table.task!r}; {name} is a {role}")


def _hardware_only(profile):
    """The profile without what the server's clock and protocol provide themselves."""
    act = dataclasses.replace(profile.actuation, latency=0.0, period_jitter=0.0, blocking_early=0.0)
    ir = dataclasses.replace(profile.ir, band=0.0, band_scope="sensor", status_period=0.0)
    camera = dataclasses.replace(profile.camera, jpeg_quality=0, frame_delay=0, drop_probability=0.0)
    return dataclasses.replace(profile, actuation=act, ir=ir, camera=camera)


class FakeRobobo:
    """A simulated Robobo behind the robot's own protocol. ``port`` 0 picks free ports (see
    :attr:`port` and :attr:`video_port` once started); ``robot_id`` k uses the robot's ports.
    ``driven`` is the scenario's robot the wire drives (a name or an index); ``tables`` drive
    other learning robots of a chase, by name."""

    def __init__(
        self, scenario: str | Scenario = "oa_obstacles", profile: str = "robobo_hardware", host: str = "127.0.0.1",
        port: int | None = 0, robot_id: int | None = None, speed: float = 1.0, seed: int = 0, faults: Faults = Faults(),
        password: str = "", fps: float = 10.0, frame_size: tuple[int, int] | None = None, fov_deg: float | None = None,
        driven: str | int = 0, tables: dict[str, QTable] | None = None,
    ):  # fmt: skip
        if speed <= 0 or not math.isfinite(speed):
            raise ValueError(f"speed must be a positive number, got {speed!r}")
        self.profile = load_reality(profile)
        scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.world = World(scenario, seed=seed, reality=_hardware_only(self.profile))
        self.world.reset()
        self.index = self.world.robot(driven).index  # the robot the wire drives
        self.roles = [spec.role for spec in scenario.robots]  # each robot's: "agent", "predator" or "prey"
        self._others = self._other_robots(tables or {}, seed)
        ir = self.profile.ir
        self._others_ir = IRReporting(ir.band, ir.status_period, ir.band_scope)  # what the others read
        self._rng = np.random.default_rng((seed, 1))  # the scripted robots' own draws
        self._phone = self._phone_camera(frame_size, fov_deg)
        self.host, self.speed, self.faults, self.password, self.fps = host, speed, faults, password, fps
        self.robot_id = robot_id  # None when the ports are given instead
        self.port = wire.control_port(robot_id) if robot_id is not None else (port or free_port_pair(host))
        self.video_port = self.port + wire.VIDEO_OFFSET
        # The stream is JPEG, as the robot's: at the profile's quality, or for a profile without
        # JPEG (the phone's own is below what a 64 x 48 frame can show) at 95 with the colour at
        # full resolution, which changes no blob state there (benchmarks/bench_jpeg.py).
        quality = self.profile.camera.jpeg_quality
        self._jpeg_params = [cv2.IMWRITE_JPEG_QUALITY, quality] if quality else [
            cv2.IMWRITE_JPEG_QUALITY, 95, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]  # fmt: skip
        self.status_period = wire.STATUS_PERIODS["FAST"]  # the app's default
        # What a test or a dry run reads back.
        self.steps = self.crashes = 0
        self.commands: list[tuple[float, int, int, float]] = []  # wall time, left, right, duration (s)
        self.dropped_at: float | None = None  # wall time the link was dropped
        self.stopped_at: float | None = None  # wall time the wheels last came to rest
        self.unlocks: list[tuple[float, float]] = []  # simulated times an UNLOCK-MOVE was sent, and its move's end
        self.first_move_at: float | None = None  # simulated time of the first wheel command
        self.eaten_at: list[float] = []  # simulated time each food item was eaten
        self.captured_at: list[float] = []  # simulated time of each capture the robot made (or, a prey, suffered)
        self._caught: set[int] = set()  # the prey captured so far
        self._substeps = 0
        self._command = (0, 0, 0.0)  # left, right, sim time it ends
        self._unlocks: list[tuple[float, str]] = []
        self._clients: set = set()
        self._video: set = set()
        self._streaming = False
        self._sent_irs: np.ndarray | None = None
        self._touching = False
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # ------------------------------------------------------------------ lifecycle

    def start(self) -> "FakeRobobo":
        self._thread = threading.Thread(target=self._run, name="fake-robobo", daemon=True)
        self._thread.start()
        if not self._ready.wait(10.0) or self._error is not None:
            raise RuntimeError(f"the fake Robobo did not start: {self._error}")
        return self

    def stop(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._done.set)
            self._thread.join(10.0)

    def __enter__(self) -> "FakeRobobo":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Run in the calling thread until interrupted (the ``fake-robobo`` command)."""
        self._run()

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as err:  # reported to start(); a thread must not die silently
            self._error = err
            self._ready.set()
            if threading.current_thread() is threading.main_thread():
                raise

    async def _main(self) -> None:
        from websockets.asyncio.server import serve

        self._loop, self._done = asyncio.get_running_loop(), asyncio.Event()
        self._first_client: float | None = None
        async with serve(self._control, self.host, self.port) as server:
            video = await asyncio.start_server(self._video_client, self.host, self.video_port)
            self._server = server
            self._ready.set()
            ticker = asyncio.create_task(self._simulate())
            await self._done.wait()
            ticker.cancel()
            video.close()
            for writer in list(self._video):
                writer.close()

    # ------------------------------------------------------------------ the link

    def _elapsed(self) -> float:
        return 0.0 if self._first_client is None else time.monotonic() - self._first_client

    async def _control(self, connection) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            hello = await asyncio.wait_for(connection.recv(), 5.0)
        except (asyncio.TimeoutError, ConnectionClosed):
            return
        if not isinstance(hello, str) or not hello.startswith("PASSWORD:") or hello[len("PASSWORD:"):].strip() != self.password:
            await connection.close(code=1008, reason="bad password")
            return
        if self._first_client is None:
            self._first_client = time.monotonic()
        self._clients.add(connection)
        self._sent_irs = None  # a new client hears every reading at the next status
        try:
            async for message in connection:
                if self.faults.reply_delay:
                    await asyncio.sleep(self.faults.reply_delay)
                self._handle(json.loads(message))
        except ConnectionClosed:
            pass
        finally:
            self._clients.discard(connection)

    async def _video_client(self, reader, writer) -> None:
        self._video.add(writer)
        try:
            await reader.read()  # until the client leaves
        finally:
            self._video.discard(writer)
            writer.close()

    def _handle(self, message: dict) -> None:
        name, params = message.get("name"), message.get("parameters", {})
        if name in ("MOVE", "MOVE-BLOCKING"):
            left, right, duration = int(float(params["lspeed"])), int(float(params["rspeed"])), float(params["time"])
            self.commands.append((time.monotonic(), left, right, duration))
            if self.first_move_at is None:
                self.first_move_at = self.world.time
            if not (left or right) and not self.at_rest:  # a stop (a timed move's end is in _step)
                self.stopped_at = time.monotonic()
            self._command = (left, right, self.world.time + duration)
            self.world.set_wheels(self.index, left, right)
            if name == "MOVE-BLOCKING":
                unlock = self.world.time + max(duration - wire.UNLOCK_EARLY, 0.0)
                self._unlocks.append((unlock, str(params.get("blockid", message.get("id", ""))), self.world.time + duration))
        elif name == "RESET-WHEELS":
            pass  # wheel positions are not kept between statuses here
        elif name == "SET-SENSOR-FREQUENCY":
            period = wire.STATUS_PERIODS.get(str(params.get("frequency")))
            if period is not None:  # the app answers anything else with "Bad parameter" and keeps its period
                self.status_period = period
        elif name == "START-STREAM":
            self._streaming = True
        elif name == "STOP-STREAM":
            self._streaming = False

    def _broadcast(self, text: str) -> None:
        for connection in list(self._clients):
            asyncio.ensure_future(self._send(connection, text))

    @staticmethod
    async def _send(connection, text: str) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            await connection.send(text)
        except ConnectionClosed:
            pass

    def drop(self) -> None:
        """Close every link now and stop listening, as the ``drop_after`` fault does."""
        asyncio.run_coroutine_threadsafe(self._drop(), self._loop).result(5.0)

    async def _drop(self) -> None:
        self.dropped_at = time.monotonic()
        self._server.close()  # gone from the network: no reconnection
        for connection in list(self._clients):
            connection.transport.abort()
        for writer in list(self._video):
            writer.transport.abort()

    def _phone_camera(self, frame_size: tuple[int, int] | None, fov_deg: float | None):
        """A camera of the phone's frame size (width, height; None: the world's) and field of
        view (None: the world's), with the blur and the pixel noise the profile gives at the
        world's frame size scaled to it; None where both are the world's."""
        spec = self.world.camera.spec
        if frame_size is None and fov_deg is None:
            return None
        width, height = frame_size or (spec.width, spec.height)
        if width < 1 or height < 1:
            raise ValueError(f"a frame size is two positive numbers of pixels (width, height), got {frame_size!r}")
        phone = PhoneCamera(self.world.camera, width, height, fov_deg)  # a true pinhole, as a phone is
        camera = self.world.reality.camera
        phone.recolour(camera.adjust_colours if camera.changes_colours else None)
        scale = phone.focal / self.world.camera.focal  # phone pixels across a simulated one
        noise = None
        if camera.pixel_noise:  # drawn now: a bank of phone-sized frames takes a moment
            noise = NoiseBank(camera.pixel_noise * scale, self.world.rng)
            noise.draw((height, width, 3))
        return phone, camera.blur * scale, noise

    def _frame(self) -> np.ndarray:
        """The frame the phone sends now."""
        if self._phone is None:
            return self.world.camera_frame(self.index)
        phone, blur, noise = self._phone
        frame = phone.render(self.world.poses, self.world.scene)[self.index]
        if blur:
            frame = cv2.GaussianBlur(frame, (0, 0), blur)
        return noise.add(frame) if noise is not None else frame

    # ------------------------------------------------------------------ the robot

    async def _simulate(self) -> None:
        dt = self.world.scenario.physics.dt
        start = time.monotonic()
        next_status = next_frame = 0.0
        while True:
            target = (time.monotonic() - start) * self.speed
            while self.world.time + dt <= target:
                self._step(dt)
            elapsed = self._elapsed()
            faults = self.faults
            if faults.drop_after is not None and self.dropped_at is None and self._first_client and elapsed >= faults.drop_after:
                await self._drop()
            if self.world.time >= next_status:
                next_status = self.world.time + self.status_period
                if faults.stop_irs_after is None or elapsed < faults.stop_irs_after:
                    self._send_irs()
                self._send_wheels()
            if self._streaming and self.world.time >= next_frame:
                next_frame = self.world.time + 1.0 / self.fps
                if faults.stop_frames_after is None or elapsed < faults.stop_frames_after:
                    self._send_frame()
            await asyncio.sleep(dt / self.speed / 2)

    def _other_robots(self, tables: dict[str, QTable], seed: int) -> dict[int, object]:
        """What drives each other robot of a chase, by index: a scripted prey's controller, its
        blob detector and IR states, or for a learning robot the :class:`TableController` of
        its table in ``tables`` (by name); a learning robot without one stands still."""
        check_tables(self.world.scenario, self.index, tables)
        chase = Chase(ir=ir_states(self.world.scenario, None))
        others: dict[int, object] = {}
        for i, spec in enumerate(self.world.scenario.robots):
            if i == self.index or spec.role == "agent":
                continue
            if spec.controller != "learning":
                role = chase.role(spec.role)
                others[i] = scripted(spec.controller, spec.difficulty), BlobDetector((role.colour,)), chase.ir
            elif spec.name in tables:
                others[i] = TableController(tables[spec.name], response=self.world.scenario.ir.response, seed=(seed, 2, i))
        return others

    def _drive_others(self) -> None:
        """One control step of the other robots, on what each senses now (its IR as the robot
        reports it), as the environment drives them."""
        readings, frames = self.world.ir().readings, self.world.camera_frames()
        if self._others_ir:
            readings = self._others_ir.report(readings.copy(), self.world.time)  # a copy: the reporting keeps what it holds
        for i, driver in self._others.items():
            if i in self._caught:
                commands = (0, 0)
            elif isinstance(driver, TableController):
                decision = driver.decide(readings[i], frames[i])
                commands = decision.left, decision.right
            else:
                controller, detector, ir = driver
                (blob,) = detector.detect(frames[i]).values()
                commands = controller.act(ir.calibrated(readings[i]), blob, self._rng)
            self.world.set_wheels(i, *commands)

    def _capture(self, contacts) -> None:
        """A predator and a prey touching is a capture: the prey leaves the arena (the driven
        robot stays, and goes where the wire drives it), and one the driven robot takes part in
        is recorded."""
        for pair in contacts:
            roles = [self.roles[i] for i in pair]
            if sorted(roles) != ["predator", "prey"]:
                continue
            prey = pair[roles.index("prey")]
            if prey in self._caught:
                continue
            self._caught.add(prey)
            if self.index in pair:
                self.captured_at.append(self.world.time)
            if prey != self.index:  # out of the game, as the environment takes it out
                self.world.take_out(prey)

    def chase_end(self) -> str | None:
        """Why the environment would have ended the driven robot's episode of the chase by now
        (None: it would not have): a prey's at its capture, a predator's once every prey is caught."""
        if self.roles[self.index] == "prey":
            return "the fake robot was caught" if self.index in self._caught else None
        prey = {i for i, role in enumerate(self.roles) if role == "prey"}
        return "every prey caught" if prey and prey <= self._caught else None

    def _step(self, dt: float) -> None:
        left, right, until = self._command
        if (left or right) and self.world.time >= until:
            self._command = (0, 0, until)
            self.world.set_wheels(self.index, 0, 0)
            self.stopped_at = time.monotonic()
        if self._others and self._substeps % self.world.scenario.physics.substeps == 0:
            self._drive_others()
        events = self.world.step(duration=dt)
        self.steps += 1
        self._substeps += 1
        self.eaten_at += [self.world.time] * len(events.food_eaten)
        self._capture(events.robot_contacts)
        touching = events.touched_solid(self.index)
        self.crashes += touching and not self._touching
        self._touching = touching
        for unlock in [u for u in self._unlocks if u[0] <= self.world.time + 1e-9]:  # time is a sum of substeps
            self._unlocks.remove(unlock)
            self.unlocks.append((self.world.time, unlock[2]))
            self._broadcast(wire.status("UNLOCK-MOVE", {"blockid": unlock[1]}))

    def _send_irs(self) -> None:
        readings = np.rint(self.world.ir().readings[self.index])
        if self._sent_irs is None or np.abs(readings - self._sent_irs).max() > wire.IR_BAND:
            self._sent_irs = readings
            self._broadcast(wire.status("IRS", wire.irs_value(readings)))

    def _send_wheels(self) -> None:
        vl, vr = self.world.robots[self.index].wheel_speeds
        self._broadcast(wire.status("WHEELS", {"wheelPosR": 0, "wheelPosL": 0, "wheelSpeedR": int(round(vr * 1000)),
                                               "wheelSpeedL": int(round(vl * 1000))}))  # fmt: skip

    def _send_frame(self) -> None:
        if not self._video:
            return
        ok, jpeg = cv2.imencode(".jpg", self._frame(), self._jpeg_params)
        packet = wire.pack_frame(jpeg.tobytes(), int(time.time() * 1000), 0, self.steps)
        for writer in list(self._video):
            writer.write(packet)

    def wait_for(self, condition, timeout: float = 2.0) -> bool:
        """Wait until ``condition()`` holds (say, a command sent has arrived), at most ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    @property
    def at_rest(self) -> bool:
        """Whether the wheels are still: no timed move under way, or a stop came last."""
        left, right, _ = self._command
        return not (left or right)

    @property
    def pose(self) -> tuple[float, float, float]:
        """The simulated robot's pose (m, m, rad): what only the simulator knows."""
        return tuple(float(v) for v in self.world.poses[self.index])
