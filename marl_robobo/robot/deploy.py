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

import csv
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_robobo.robot.controller import TableController
from marl_robobo.robot.real import RealRobobo, RobotLinkError
from marl_robobo.sim.geometry import IR_NAMES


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
    startup: float = 3.0  # s to wait for the first IR status (and frame)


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
        deadline = time.monotonic() + self.limits.startup / self.limits.clock
        while time.monotonic() < deadline:
            ir_age, frame_age, _ = self._ages()
            if math.isfinite(ir_age) and math.isfinite(frame_age):
                return
            time.sleep(0.02)
        raise StaleData(f"no IR status{' or frame' if self.controller.needs_camera else ''} came within "
                        f"{self.limits.startup:g} s of connecting")  # fmt: skip

    # ------------------------------------------------------------------ the loop

    def run(self, steps: int, display=None) -> None:
        """Run up to ``steps`` control steps; ``display(deployment, row)`` sees every step."""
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
