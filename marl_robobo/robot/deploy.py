"""Deploy: a saved table's greedy policy run on a Robobo, with the safety limits and a log.

Each control step reads the latest IR status and frame, checks their ages, runs the table
(:class:`~marl_robobo.robot.controller.TableController`: the environments' own perception
code), and sends a timed move of two control periods, so that a robot whose link or loop
dies stops by itself. Around that:

- a step on stale data is refused and the wheels stopped: no status of any kind for
  ``max_link_age`` seconds (the link is silent), no IR status for ``max_ir_age`` (the robot
  sends one only when a reading moves by more than 15, so in open space none may come for
  many seconds: only a long silence counts), or, for a task that sees, no frame for
  ``max_frame_age``;
- a watchdog thread stops the wheels when the loop stalls for more than two periods;
- a failed link is retried with backoff (``reconnects`` times), and then ends the run with a
  :class:`~marl_robobo.robot.real.RobotLinkError`;
- Ctrl-C stops the motors before the program exits;
- every step is a row of a tidy CSV log (time, readings, state, action, wheel commands, data
  ages, the loop's latency), flushed as it is written, so a dropped link loses nothing.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_robobo.robot.controller import TableController
from marl_robobo.robot.fake import FakeRobobo, Faults, fake_opponents, free_robot_id
from marl_robobo.robot.real import RealRobobo, RobotLinkError
from marl_robobo.sim import load_scenario
from marl_robobo.sim.geometry import IR_NAMES
from marl_robobo.sim.scenario import Scenario


class StaleData(RuntimeError):
    """A step was refused: what the robot sent is older than the limit."""


@dataclass(frozen=True)
class Limits:
    """The loop's timing (in seconds of the robot's clock) and its data-age limits (in seconds
    of the wall clock: the link, the threads and the network live on it)."""

    period: float = 0.2  # s per control step, as in training
    clock: float = 1.0  # robot seconds per wall second: 1 on a real robot, a fake robot's speed
    max_link_age: float = 0.5  # s without any status from the robot
    max_ir_age: float = 30.0  # s without an IR status: none comes while no reading moves by 15
    max_frame_age: float = 0.5  # s without a camera frame (tasks that see)
    reconnects: int = 3  # tries after a failed link, 0.5 s, 1 s, 2 s apart
    startup: float = 3.0  # s (wall clock) to wait for the first IR status (and frame): connecting and streaming take their time


def _log_columns() -> list[str]:
    return ["step", "time", *[f"ir_{n}" for n in IR_NAMES], "state", "action", "left", "right", "ir_age", "frame_age",
            "link_age", "latency_ms"]  # fmt: skip


class Deployment:
    """One run of a table on a robot; :meth:`run` does the steps, :attr:`summary` tells them."""

    def __init__(self, controller: TableController, robot: RealRobobo, log: Path | None = None, limits: Limits = Limits()):
        self.controller, self.robot, self.limits = controller, robot, limits
        self.log_path = log
        self.latencies: list[float] = []
        self.steps = 0
        self.actions: dict[str, int] = {}
        self.stopped_by: str = ""
        self._last_tick = time.monotonic()
        self._running = False
        self._watchdog_stops = 0

    # ------------------------------------------------------------------ safety

    def _watchdog(self) -> None:
        while self._running:
            time.sleep(self.limits.period / self.limits.clock / 2)
            if self._running and time.monotonic() - self._last_tick > 2 * self.limits.period / self.limits.clock:
                self._safe_stop()
                self._watchdog_stops += 1
                self._last_tick = time.monotonic()

    def _safe_stop(self) -> None:
        try:
            self.robot.stop()
        except RobotLinkError:
            pass  # a robot we cannot reach stops by itself when its last timed move ends

    def _ages(self) -> tuple[float, float, float]:
        frame = self.robot.frame_age() if self.controller.needs_camera else 0.0
        return self.robot.ir_age(), frame, self.robot.link_age()

    def _check_ages(self, ir_age: float, frame_age: float, link_age: float) -> None:
        limits = self.limits
        for what, age, limit in (("any status", link_age, limits.max_link_age), ("an IR status", ir_age, limits.max_ir_age),
                                 ("a camera frame", frame_age, limits.max_frame_age)):  # fmt: skip
            if age > limit:
                raise StaleData(f"step refused and wheels stopped: {what} is {age:.2f} s old (limit {limit:g} s)")

    def _wait_for_data(self) -> None:
        deadline = time.monotonic() + self.limits.startup
        while time.monotonic() < deadline:
            ir_age, frame_age, _ = self._ages()
            if math.isfinite(ir_age) and math.isfinite(frame_age):
                return
            time.sleep(0.02)
        raise StaleData(f"no IR status{' or frame' if self.controller.needs_camera else ''} came within "
                        f"{self.limits.startup:g} s of connecting")  # fmt: skip

    # ------------------------------------------------------------------ the loop

    def run(self, steps: int, display=None, until=None) -> None:
        """Run up to ``steps`` control steps; ``display(deployment, row)`` sees every step, and
        ``until()``, after every step, ends the run when it gives a reason (a string)."""
        log = open(self.log_path, "w", newline="") if self.log_path else None
        writer = csv.writer(log) if log else None
        if writer:
            writer.writerow(_log_columns())
            log.flush()
        self._running = True
        watchdog = threading.Thread(target=self._watchdog, name="deploy-watchdog", daemon=True)
        start = time.monotonic()
        try:
            self._wait_for_data()
            self._last_tick = time.monotonic()
            watchdog.start()
            for step in range(steps):
                tick = time.monotonic()
                self._last_tick = tick
                ages = self._ages()
                self._check_ages(*ages)
                readings = self.robot.read_irs()
                frame = self.robot.read_image_front() if self.controller.needs_camera else None
                decision = self.controller.decide(readings, frame)
                self._drive(decision.left, decision.right)
                latency = time.monotonic() - tick  # wall seconds from reading the data to the command sent
                self.latencies.append(latency)
                self.steps += 1
                self.actions[decision.action] = self.actions.get(decision.action, 0) + 1
                row = [step, round(tick - start, 4), *readings, decision.state_name, decision.action, decision.left,
                       decision.right, *(round(a, 4) for a in ages), round(1000 * latency, 2)]  # fmt: skip
                if writer:
                    writer.writerow(row)
                    log.flush()
                if display is not None:
                    display(self, dict(zip(_log_columns(), row)))
                reason = until() if until is not None else None
                if reason:
                    self.stopped_by = reason
                    return
                time.sleep(max(0.0, tick + self.limits.period / self.limits.clock - time.monotonic()))
            self.stopped_by = f"finished {steps} steps"
        except KeyboardInterrupt:
            self.stopped_by = "interrupted (Ctrl-C): wheels stopped"
            raise
        except (StaleData, RobotLinkError) as err:
            self.stopped_by = str(err)
            raise
        finally:
            self._running = False
            self._safe_stop()
            if log:
                log.close()

    def _drive(self, left: int, right: int) -> None:
        """A timed move of two periods; a failed link is retried with backoff, then raised."""
        for attempt in range(self.limits.reconnects + 1):
            try:
                self.robot.drive(left, right, 2 * self.limits.period)
                return
            except RobotLinkError:
                if attempt == self.limits.reconnects:
                    raise
                time.sleep(0.5 * 2**attempt)
                try:
                    self.robot.close()
                    self.robot.connect()
                except RobotLinkError:
                    continue

    @property
    def summary(self) -> dict:
        latencies = np.array(self.latencies) * 1000
        return {
            "steps": self.steps, "stopped_by": self.stopped_by, "actions": dict(sorted(self.actions.items())),
            "latency_ms_p50": float(np.percentile(latencies, 50)) if len(latencies) else math.nan,
            "latency_ms_p99": float(np.percentile(latencies, 99)) if len(latencies) else math.nan,
            "watchdog_stops": self._watchdog_stops,
        }  # fmt: skip


def parse_robot(robot: str) -> tuple[str, int | None, str | None]:
    """``HOST[:ROBOT_ID]`` -> (host, robot id, None); ``sim:SCENARIO`` -> ("sim", None, scenario)."""
    host, _, rest = robot.partition(":")
    if host == "sim":
        return host, None, rest or "oa_obstacles"
    if not host:
        raise ValueError(f"expected HOST[:ROBOT_ID] or sim:SCENARIO, got {robot!r}")
    try:
        return host, int(rest) if rest else 0, None
    except ValueError:
        raise ValueError(f"expected HOST[:ROBOT_ID] with an integer id, got {robot!r}") from None


def robot_address(
    stack: contextlib.ExitStack, robot: str, profile: str = "robobo_hardware", speed: float = 1.0, seed: int = 0,
    faults=None, frame_size: tuple[int, int] | None = None, fov_deg: float | None = None, loaded: Scenario | None = None,
    **fake_options,
) -> tuple[tuple[str, int], FakeRobobo | None]:
    """The (host, robot id) of ``robot`` (``HOST[:ROBOT_ID]``, or ``sim:SCENARIO``), and for
    ``sim:`` the fake Robobo started for it in ``stack`` (in SCENARIO, or ``loaded`` where the
    caller has loaded it, under ``profile`` at ``speed``, with ``faults``, sending frames of
    ``frame_size`` at ``fov_deg``, and ``fake_options``, such as the robot it drives; None for a
    real robot). ``frame_size`` with a real robot is an error: it sends its own."""
    host, robot_id, scenario = parse_robot(robot)
    if host != "sim":
        if frame_size is not None:
            raise ValueError("frame_size is the size of a fake robot's frames (sim:SCENARIO); a real robot sends its own")
        return (host, robot_id), None
    robot_id = free_robot_id()
    fake = stack.enter_context(FakeRobobo(loaded or scenario, profile, robot_id=robot_id, speed=speed, seed=seed, faults=faults or Faults(),
                                          frame_size=frame_size, fov_deg=fov_deg, **fake_options))  # fmt: skip
    return ("127.0.0.1", robot_id), fake


def _steps_from_first_move(fake: FakeRobobo, at: float | None, period: float) -> float | None:
    """Control steps of ``period`` s from a fake robot's first wheel command to the simulated
    time ``at`` (None: not yet), to a hundredth (the times are sums of physics substeps)."""
    return None if at is None or fake.first_move_at is None else round((at - fake.first_move_at) / period, 2)


def food_summary(fake: FakeRobobo, period: float) -> dict:
    """What a fake robot in a scenario with food ate: the count, and the control steps from
    its first wheel command to the last item (None while some are left)."""
    total, eaten = len(fake.world.food_positions), len(fake.eaten_at)
    steps = _steps_from_first_move(fake, fake.eaten_at[-1] if eaten == total else None, period)
    return {"simulated_food_eaten": eaten, "simulated_food": total, "steps_to_all_food": steps}


def chase_summary(fake: FakeRobobo, period: float) -> dict:
    """What a fake robot in a chase did: its captures (a prey's: of it), and the control steps
    from its first wheel command to the first (None without one)."""
    first = fake.captured_at[0] if fake.captured_at else None
    return {"simulated_captures": len(fake.captured_at), "steps_to_capture": _steps_from_first_move(fake, first, period)}


def driven_robot(table, scenario: Scenario, agent: str | None = None) -> int:
    """The robot of ``scenario`` a fake Robobo running ``table`` drives: for a chase table the
    robot named ``agent`` if it has the table's role, else the first that has; for another
    task the first. A scenario without a robot of the table's role is a ValueError."""
    _, _, role = table.task.partition(".")
    if not role:
        return 0
    roles = [spec.role for spec in scenario.robots]
    names = [spec.name for spec in scenario.robots]
    if agent in names and roles[names.index(agent)] == role:
        return names.index(agent)
    if role not in roles:
        raise ValueError(f"this table is a {role}'s; {scenario.name} has no {role} robot for it to drive: give a chase scenario")
    return roles.index(role)


def check_capture(scenario: Scenario | None) -> None:
    """A run can end at a capture only on a fake robot (``scenario``; None: a real robot) in a chase; else a ValueError."""
    if scenario is None:
        raise ValueError("ends a run at a fake robot's capture, for --robot sim:SCENARIO: a real robot cannot tell one")
    if not scenario.is_chase:
        raise ValueError(f"ends a run at a fake robot's capture: {scenario.name} is not a chase scenario")


def check_log_dir(log_dir: Path | None, overwrite: bool = False) -> None:
    """A deploy log goes to a folder without one, unless told to ``overwrite`` it (a run on a
    robot cannot be run again as it was): else a FileExistsError."""
    if log_dir is not None and not overwrite and (Path(log_dir) / "deploy.csv").exists():
        raise FileExistsError(f"{log_dir} already holds a deploy log (deploy.csv): give another folder, or overwrite it")


def deploy(
    table, robot: str, steps: int, log_dir: Path | None = None, profile: str = "robobo_hardware", speed: float = 1.0,
    seed: int = 0, display=None, faults=None, limits: Limits | None = None, epsilon: float = 0.0,
    camera_fov: float | None = None, frame_size: tuple[int, int] | None = None, camera_tilt: float | None = None,
    agent: str | None = None, opponents: dict | None = None, until_capture: bool = False, overwrite: bool = False,
) -> dict:  # fmt: skip
    """Run a table's greedy policy on ``robot`` (``HOST[:ROBOT_ID]``, or ``sim:SCENARIO`` for a
    fake Robobo started here under ``profile`` at ``speed``) for up to ``steps`` steps; returns
    the summary, its ``outcome`` ``"finished"``, ``"interrupted"`` (Ctrl-C) or ``"stopped"``
    (stale data or a failed link, the reason in ``stopped_by``). Writes ``deploy.csv``,
    ``summary.json`` and their figure ``deploy.png`` into ``log_dir`` (one that holds a log
    already is a FileExistsError, unless ``overwrite``). The readings are taken to follow the
    hardware IR curve, or the fake robot's. With ``epsilon``, a uniformly random action instead
    of the greedy one at that share of the steps. ``camera_fov`` is the phone's horizontal field
    of view in degrees (None: the simulated camera's) and ``camera_tilt`` how far it looks down,
    in degrees (None: as the simulated camera does); its frames are brought to the simulated
    camera's size and view. A fake robot sends frames of ``frame_size`` (width, height; None:
    the simulated camera's) at that field of view; ``frame_size`` with a real robot is an error.
    On a fake robot a chase table drives the robot named ``agent`` (or the first of its role;
    :func:`driven_robot`), and ``opponents``, other tables by agent name (a co-training run's),
    drive the scenario's other learning robots of those names (:func:`fake_opponents`); with
    ``until_capture`` the run ends where the environment ends the driven robot's episode
    (:meth:`FakeRobobo.chase_end`: a prey's at its capture, a predator's once every prey is
    caught; a real robot cannot tell one: a ValueError, as is a scenario without a chase). A
    robot that cannot be reached raises :class:`RobotLinkError`."""
    check_log_dir(log_dir, overwrite)
    fake_options = {}
    _, _, scenario = parse_robot(robot)
    if scenario is not None:
        scenario = load_scenario(scenario)
        driven = driven_robot(table, scenario, agent)
        fake_options = {"loaded": scenario, "driven": driven, "tables": fake_opponents(opponents or {}, scenario, driven)}
    if until_capture:
        check_capture(scenario)
    with contextlib.ExitStack() as stack:
        address, fake = robot_address(stack, robot, profile, speed, seed, faults, frame_size, camera_fov, **fake_options)
        response = fake.world.scenario.ir.response if fake else "hardware"
        controller = TableController(table, response=response, seed=seed, epsilon=epsilon, camera_fov=camera_fov,
                                     camera_tilt=camera_tilt)  # fmt: skip
        limits = limits or Limits(clock=speed if fake else 1.0)
        if log_dir:
            log_dir.mkdir(parents=True, exist_ok=True)
        link = RealRobobo(*address, camera=controller.needs_camera).connect()
        stack.callback(link.close)
        run = Deployment(controller, link, log_dir / "deploy.csv" if log_dir else None, limits)
        outcome = "finished"
        try:
            run.run(steps, display, fake.chase_end if until_capture else None)
        except KeyboardInterrupt:
            outcome = "interrupted"
        except (StaleData, RobotLinkError):
            outcome = "stopped"
        summary = {"outcome": outcome, "epsilon": epsilon, "camera_fov_deg": camera_fov or controller.camera.fov_deg,
                   "camera_tilt_deg": controller.camera.tilt_deg if camera_tilt is None else camera_tilt,
                   "table_camera_tilt_deg": controller.camera.tilt_deg, **run.summary}  # fmt: skip
        if fake is not None:
            # The stop is on its way; after a dropped link none can come, and the last timed move ends.
            fake.wait_for(lambda: (fake.commands and fake.commands[-1][1:3] == (0, 0)) or (fake.dropped_at is not None and fake.at_rest))
            summary.update(simulated_crashes=fake.crashes, crashes_per_1000_steps=1000.0 * fake.crashes / max(run.steps, 1),
                           last_wheel_command=list(fake.commands[-1][1:3]) if fake.commands else None)  # fmt: skip
            if len(fake.world.food_positions):
                summary.update(food_summary(fake, limits.period))
            if fake.world.scenario.is_chase:
                summary.update(chase_summary(fake, limits.period), simulated_robot=fake.world.robots[fake.index].name,
                               opponent_tables=sorted(fake_options["tables"]))  # fmt: skip
            if fake.dropped_at is not None and fake.stopped_at is not None and fake.at_rest:
                # 0 when a stop (the watchdog's, say) had stilled the wheels before the link went
                summary["link_lost_to_wheels_still_s"] = max(0.0, fake.stopped_at - fake.dropped_at)
    if log_dir:
        (log_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        _save_log_figure(log_dir, summary, limits, controller)
    return summary


def _save_log_figure(log_dir: Path, summary: dict, limits: Limits, controller: TableController) -> Path:
    """``deploy.png`` beside the log: :func:`~marl_robobo.analysis.deploy.plot_deploy`, with the
    table's states and the ages that stop a run (an IR status may be long in coming: its limit
    is left off)."""
    from marl_robobo.analysis.deploy import load_deploy_log, plot_deploy
    from marl_robobo.analysis.plots import save_figure

    ages = {"link_age": limits.max_link_age, **({"frame_age": limits.max_frame_age} if controller.needs_camera else {})}
    figure = plot_deploy(load_deploy_log(log_dir)[0], summary, ages, list(controller.table.states))
    return save_figure(figure, log_dir / "deploy.png")
