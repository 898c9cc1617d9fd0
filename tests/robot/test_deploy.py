"""The robot side for real, with no hardware: robobopy's own client and our adapter against the
fake Robobo, which speaks the robot's protocol from a simulated world; deploy's safety limits
under injected faults. Every server binds to 127.0.0.1 on free ports and is stopped by the
test that started it."""

import csv
import os
import signal
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest

from marl_robobo.envs import ForagingEnv, ObstacleAvoidanceEnv
from marl_robobo.envs.predator_prey_v0 import PredatorPreyEnv
from marl_robobo.learning import QTable
from marl_robobo.robot.controller import TableController
from marl_robobo.robot.deploy import Deployment, Limits, StaleData, chase_summary, food_summary
from marl_robobo.robot.fake import FakeRobobo, Faults, free_robot_id
from marl_robobo.robot.real import RealRobobo, RobotLinkError, wait_connected
from marl_robobo.sim import BlobDetector, World
from marl_robobo.sim.camera import CameraMismatch, match_camera
from marl_robobo.sim.geometry import IR_NAMES
from marl_robobo.tasks.actions import CHASE_ACTIONS
from marl_robobo.tasks.predator_prey import PREDATOR_STATES
from marl_robobo.tasks.single import OA_STATES

robobopy = pytest.importorskip("robobopy.Robobo")

SPEED = 5.0  # the fake robot's clock: simulated seconds per wall second


def turn_away_table(tmp_path) -> QTable:
    """The hand-written table "turn away from an obstacle, otherwise forwards" (see the README),
    saved with the options of obstacle_avoidance_dr."""
    actions = ("forwards", "up_left", "up_right", "back_left", "back_right", "backwards")
    best = {"object_front": "back_right", "object_left": "back_left", "object_right": "back_right",
            "object_back_left": "forwards", "object_back_right": "forwards", "object_back_left_and_right": "forwards",
            "nothing": "forwards"}  # fmt: skip
    values = np.array([[1.0 if a == best[s] else 0.0 for a in actions] for s in OA_STATES])
    env = {"ir_threshold": 16.0, "ir_priority": "stronger", "reverse_speed": 30}
    table = QTable("obstacle_avoidance", OA_STATES, actions, values, metadata={"env": env})
    table.save(tmp_path / "q_table.json")
    return table


def connect(fake: FakeRobobo, camera: bool = False) -> RealRobobo:
    return RealRobobo("127.0.0.1", fake.robot_id, timeout=10.0, camera=camera).connect()


def first_frame(robot: RealRobobo, timeout: float = 3.0):
    """The first frame the adapter has from the stream, or None after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while robot.read_image_front() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    return robot.read_image_front()


@pytest.fixture
def fake_factory():
    started = []

    def make(**kwargs) -> FakeRobobo:
        fake = FakeRobobo(kwargs.pop("scenario", "oa_obstacles"), robot_id=free_robot_id(), speed=kwargs.pop("speed", SPEED), **kwargs)
        started.append(fake.start())
        return fake

    yield make
    for fake in started:
        fake.stop()


def test_a_dithering_controller_leaves_its_greedy_action_at_its_share_of_the_steps(tmp_path):
    readings = np.zeros(8)  # nothing near: "nothing" and its greedy action, every time
    greedy = TableController(turn_away_table(tmp_path))
    dithering = TableController(turn_away_table(tmp_path), seed=1, epsilon=0.4)
    plain = {greedy.decide(readings).action for _ in range(50)}
    assert len(plain) == 1
    actions = [dithering.decide(readings).action for _ in range(3000)]
    assert abs(np.mean([a not in plain for a in actions]) - 0.4 * 5 / 6) < 0.03
    with pytest.raises(ValueError, match="epsilon"):
        TableController(turn_away_table(tmp_path), epsilon=1.5)


def test_a_controller_keeps_to_the_tables_action_mask(tmp_path):
    table = turn_away_table(tmp_path)
    table.values[OA_STATES.index("object_back_left")] = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]  # reverse into what is behind
    readings = np.zeros(8)
    readings[0] = 1000.0  # BackL, close: "object_back_left"
    assert TableController(table).decide(readings).action == "backwards"
    table.metadata["env"]["mask_reverse_behind"] = True
    assert TableController(table).decide(readings).state_name == "object_back_left"
    assert TableController(table).decide(readings).action in ("forwards", "up_left", "up_right")  # allowed, tied
    dithering = TableController(table, seed=1, epsilon=1.0)
    assert {dithering.decide(readings).action for _ in range(300)} == {"forwards", "up_left", "up_right"}


def test_a_turn_memory_table_on_the_robot_remembers_its_last_turn_as_the_environment_does():
    env = ObstacleAvoidanceEnv(turn_memory=True)
    actions = [a.name for a in env.task.actions]
    values = np.zeros((len(env.task.states), len(actions)))
    values[env.task.states.index("object_front"), actions.index("back_left")] = 1.0
    values[env.task.states.index("object_back_left_turning_right"), actions.index("up_right")] = 1.0  # keep turning
    values[env.task.states.index("object_back_left"), actions.index("up_left")] = 1.0
    controller = TableController(QTable("obstacle_avoidance", env.task.states, actions, values, metadata={"env": {"turn_memory": True}}))
    ahead, behind = np.zeros(8), np.zeros(8)
    ahead[IR_NAMES.index("FrontC")], behind[IR_NAMES.index("BackL")] = 1000.0, 1000.0
    assert controller.decide(behind).state_name == "object_back_left"  # nothing done yet
    assert controller.decide(ahead).action == "back_left"
    decision = controller.decide(behind)  # reversed on the arc that turns the robot right
    assert (decision.state_name, decision.action) == ("object_back_left_turning_right", "up_right")
    assert controller.decide(behind).state_name == "object_back_left_turning_right"  # still turning right


def test_a_searching_foraging_table_drives_on_when_nothing_has_been_seen_for_long(tmp_path):
    """A table trained with ``search_steps`` keeps its 13th state on the robot: the controller
    counts the steps without food in view as the environment does."""
    env = ForagingEnv(last_seen_steps=2, search_steps=4)
    actions = [a.name for a in env.task.actions]
    values = np.zeros((len(env.task.states), len(actions)))
    values[env.task.states.index("nothing"), actions.index("back_right")] = 1.0
    values[env.task.states.index("nothing_searching"), actions.index("forwards")] = 1.0
    QTable("foraging", env.task.states, actions, values, metadata={"env": {"last_seen_steps": 2, "search_steps": 4}}).save(tmp_path / "q.json")
    controller = TableController(QTable.load(tmp_path / "q.json"))
    decisions = [controller.decide(np.zeros(8), np.zeros((48, 64, 3), np.uint8)) for _ in range(6)]
    assert [d.state_name for d in decisions] == ["nothing"] * 4 + ["nothing_searching"] * 2
    assert [d.action for d in decisions] == ["back_right"] * 4 + ["forwards"] * 2


def pursuit_values(states) -> np.ndarray:
    """A hand-written chase table's values over ``states`` (a predator's or a prey's): towards
    the other robot in view, round where it was last seen, away from an obstacle (as a
    predator's, 9 captures of the wanderer in 10 episodes in the environment)."""
    best = {"far_left": "up_left", "far_centre": "forwards", "far_right": "up_right",
            "close_left": "up_left", "close_centre": "forwards", "close_right": "up_right",
            "object_front": "turn_cw_or_forwards", "object_left": "up_right", "object_right": "up_left",
            "nothing_last_seen_left": "turn_ccw_or_forwards", "nothing_last_seen_right": "turn_cw_or_forwards",
            "nothing": "turn_ccw_or_forwards"}  # fmt: skip
    target = states[0].split("_")[0]  # "prey" or "predator"
    actions = [a.name for a in CHASE_ACTIONS]
    return np.array([[1.0 if a == best[s.removeprefix(f"{target}_")] else 0.0 for a in actions] for s in states])


def pursuit_table(tmp_path=None, name: str = "", scenario: str | None = None) -> QTable:
    """:func:`pursuit_values` as a predator's table (trained in ``scenario``: None, the
    environment's default), saved in ``tmp_path`` as ``name`` where given."""
    table = QTable("predator_prey.predator", PREDATOR_STATES, [a.name for a in CHASE_ACTIONS], pursuit_values(PREDATOR_STATES),
                   metadata={"env": {"scenario": scenario} if scenario else {}})  # fmt: skip
    if tmp_path is not None:
        table.save(tmp_path / name)
    return table


@pytest.mark.parametrize("agent", ["predator_0", "prey_0"])
def test_a_chase_tables_controller_takes_the_states_the_environment_takes(agent):
    """A predator's or a learning prey's table on the robot: from the robot's own readings and
    frame, the controller's state is the environment's, step for step, and its greedy action
    drives the robot there as the environment's table would."""
    env = PredatorPreyEnv(scenario="predator_prey_learning")
    role = agent.split("_")[0]
    task, states = env.agent_table_labels(agent)
    actions = [a.name for a in env.task.actions]
    values = pursuit_values(states) + 0.1 * np.random.default_rng(0).random((len(states), len(actions)))  # ties broken
    controller = TableController(QTable(task, states, actions, values, metadata={"env": {"scenario": "predator_prey_learning"}}),
                                 response="simulation")  # fmt: skip
    assert controller.task.name == f"predator_prey.{role}" and controller.needs_camera
    tables = {a: values if a == agent else pursuit_values(env.agent_table_labels(a)[1]) for a in env.possible_agents}  # they meet
    robot, seen, steps = env.robot_of[agent], 0, 0
    for seed in range(8):  # the robots meet, and most episodes end in a capture within 100 steps
        _, infos = env.reset(seed=seed)
        controller.memory = {}
        while agent in env.agents:
            decision = controller.decide(infos[agent]["ir"], env.world.camera_frames()[robot])
            assert decision.state == infos[agent]["state"], (seed, steps)
            assert decision.action == actions[int(np.argmax(values[decision.state]))]
            seen += infos[agent]["sees_target"]
            moves = {a: int(np.argmax(tables[a][infos[a]["state"]])) for a in env.agents}
            _, _, _, _, infos = env.step(moves)
            steps += 1
    assert seen > 50 and steps > 300, (seen, steps)  # the other robot was in view often enough to test the blob states


def test_the_fake_robots_scripted_prey_runs_until_the_robot_catches_it():
    """In a chase scenario the fake's other robots run their scripts on what they sense (the
    wanderer drives), and a predator robot touching the prey captures it: the prey leaves the
    arena, as in the environment, and deploy's summary counts the capture from the first
    wheel command."""
    fake = FakeRobobo("predator_prey", seed=0)
    dt, substeps, period = fake.world.scenario.physics.dt, fake.world.scenario.physics.substeps, 0.2
    prey = fake.world.robots[1]
    start = np.array(prey.body.position)
    for _ in range(5 * substeps):  # a second of the robot's time
        fake._step(dt)
    assert np.linalg.norm(np.array(prey.body.position) - start) > 0.05
    assert chase_summary(fake, period) == {"simulated_captures": 0, "steps_to_capture": None}
    fake.first_move_at = fake.world.time
    x, y = prey.body.position
    fake.world.robots[0].body.position = (x + 0.1, y)  # the predator's body against the prey's
    fake._step(dt)
    assert len(fake.captured_at) == 1 and fake.world.taken_out == {1}
    assert chase_summary(fake, period) == {"simulated_captures": 1, "steps_to_capture": pytest.approx(dt / period, abs=0.005)}
    fake.world.robots[0].body.position = (x + 1.0, y)  # out of reach again
    for _ in range(2 * substeps):
        fake._step(dt)
    caught_at = np.array(prey.body.position)
    for _ in range(5 * substeps):
        fake._step(dt)
    assert np.linalg.norm(np.array(prey.body.position) - caught_at) < 1e-3 and len(fake.captured_at) == 1


def test_the_fake_drives_the_robot_it_is_told_and_a_table_drives_a_learning_opponent():
    """The wire can drive any robot of the scenario (here the learning prey); a table given for
    another learning robot drives it on what it senses (the pursuit table's predator catches
    the prey standing still, which a predator standing still never would); a table for a
    robot that is not another learning one, or of the wrong role, is refused."""
    predator = pursuit_table(scenario="predator_prey_learning")
    fake = FakeRobobo("predator_prey_learning", seed=0, driven="prey_0", tables={"predator_0": predator})
    dt, substeps = fake.world.scenario.physics.dt, fake.world.scenario.physics.substeps
    assert fake.index == 1 and fake.roles[fake.index] == "prey"
    for _ in range(200 * substeps):
        fake._step(dt)
        if fake.captured_at:
            break
    assert len(fake.captured_at) == 1  # the driven prey was caught by the table-driven predator
    fake = FakeRobobo("predator_prey_learning", seed=0, driven="prey_0")
    start = fake.world.poses.copy()
    fake._handle({"name": "MOVE", "parameters": {"lspeed": 50, "rspeed": 50, "time": 1.0}})
    for _ in range(substeps):
        fake._step(dt)
    moved = np.linalg.norm(fake.world.poses[:, :2] - start[:, :2], axis=1)
    assert moved[1] > 0.02 and moved[0] < 1e-6, moved  # the wire drives the prey; the predator, without a table, stands still
    with pytest.raises(ValueError, match="'prey_0' is not one in predator_prey"):  # a scripted prey keeps its script
        FakeRobobo("predator_prey", tables={"prey_0": predator})
    with pytest.raises(ValueError, match="'predator_0' is not one"):  # the wire drives it
        FakeRobobo("predator_prey_learning", tables={"predator_0": predator})
    with pytest.raises(ValueError, match="is for 'predator_prey.predator'; prey_0 is a prey"):
        FakeRobobo("predator_prey_learning", tables={"prey_0": predator})


def test_the_fakes_other_robots_read_their_ir_as_the_robot_reports_it():
    """A table-driven opponent reads its IR as the environment's robots do under the profile,
    and as the robot reports: its eight readings hold until one of them senses a move of more
    than the 15-unit band, and then all eight are refreshed, as the robot's status carries them
    all; the sensed readings (noisy, so they move by a unit or two every step) would not."""
    fake = FakeRobobo("predator_prey_learning", seed=0, driven="prey_0", tables={"predator_0": pursuit_table()})
    dt, substeps = fake.world.scenario.physics.dt, fake.world.scenario.physics.substeps
    controller, read, sensed = fake._others[0], [], []
    decide = controller.decide

    def reading(readings, frame=None):  # what the table-driven predator reads, its own decision still made
        read.append(np.array(readings, dtype=float))
        sensed.append(fake.world.ir().readings[0].copy())
        return decide(readings, frame)

    controller.decide = reading
    for _ in range(100 * substeps):
        fake._step(dt)
    read, sensed = np.array(read), np.array(sensed)
    assert len(read) == 100
    held = (read[1:] == read[:-1]).all(axis=1)
    refreshed = (read[1:] == sensed[1:]).all(axis=1)
    assert (held | refreshed).all()  # all eight hold, or all eight take what is sensed
    passed = np.abs(sensed[1:] - read[:-1]).max(axis=1) > 15
    assert (refreshed[~held] == passed[~held]).all() and (passed <= ~held).all()  # a status exactly when one moved past the band
    assert (np.abs(read - sensed) <= 15).all()  # so no reading lags what is sensed by more than the band
    within = (np.abs(sensed[1:] - read[:-1]) > 0) & (np.abs(sensed[1:] - read[:-1]) <= 15)
    assert within[~held].any()  # a status refreshes readings that moved less than the band too
    small = np.abs(np.diff(sensed, axis=0))
    assert ((small > 0) & (small <= 15)).mean() > 0.2  # the sensed readings move within the band all the time


def test_deploy_runs_a_predator_run_folders_table_from_the_command_line(tmp_path):
    """A co-training run folder holds a table per agent: deploy asks which, and runs the
    predator's on the fake robot against its scripted prey, or the learning prey's against
    the run's predator table; a table on a fake whose scenario has no robot of its role is
    refused before the robot moves."""
    import json

    from click.testing import CliRunner

    from marl_robobo.cli import main

    run = tmp_path / "run"
    run.mkdir()
    pursuit_table(run, "q_table_predator_0.json")
    prey = PredatorPreyEnv(scenario="predator_prey_learning")
    task, states = prey.agent_table_labels("prey_0")
    QTable(task, states, [a.name for a in prey.task.actions], metadata={"env": {"scenario": "predator_prey_learning"}}).save(
        run / "q_table_prey_0.json")  # fmt: skip
    base = ["deploy", str(run), "--robot", "sim:predator_prey", "--steps", "60", "--speed", "10", "--log", str(tmp_path / "log"),
            "--overwrite"]  # fmt: skip
    result = CliRunner().invoke(main, base)
    assert result.exit_code == 2 and "--agent" in result.output and "predator_0, prey_0" in result.output, result.output
    result = CliRunner().invoke(main, [*base, "--agent", "prey_1"])
    assert result.exit_code == 2 and "no table for 'prey_1'" in result.output, result.output
    result = CliRunner().invoke(main, [*base[:2], "--robot", "sim:oa_obstacles", *base[4:], "--agent", "prey_0"])
    assert result.exit_code == 2 and "a prey's; oa_obstacles has no prey robot" in result.output, result.output
    result = CliRunner().invoke(main, [*base, "--agent", "predator_0"])
    assert result.exit_code == 0, result.output
    assert "closed connection" not in result.output  # robobopy's print when the link closes is kept out
    summary = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert summary["outcome"] == "finished" and summary["steps"] == 60 and summary["simulated_captures"] in (0, 1)
    assert summary["simulated_robot"] == "predator_0" and summary["opponent_tables"] == []  # the prey runs its script
    with open(tmp_path / "log" / "deploy.csv") as f:
        assert {row["state"] for row in csv.DictReader(f)} <= set(PREDATOR_STATES)
    result = CliRunner().invoke(main, [*base[:2], "--robot", "sim:predator_prey_learning", *base[4:], "--agent", "prey_0"])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert summary["simulated_robot"] == "prey_0" and summary["opponent_tables"] == ["predator_0"]
    with open(tmp_path / "log" / "deploy.csv") as f:
        assert {row["state"] for row in csv.DictReader(f)} <= set(states)


def test_a_two_against_two_co_training_runs_tables_drive_the_fake_robot_and_its_opponents(tmp_path):
    """Co-training on predator_prey_2v2 (predator_prey_2v2_cotrain: two predators, a learning
    prey and a scripted one) saves a table per learning robot; deployed as the second predator
    on the fake robot, the run's other tables drive the first predator and the learning prey
    inside it, and both move."""
    import json

    from click.testing import CliRunner

    from marl_robobo.cli import main

    result = CliRunner().invoke(main, ["train", "predator_prey_2v2_cotrain", "--epochs", "2", "--steps", "50", "--no-evaluate",
                                       "--out", str(tmp_path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    run = tmp_path / "predator_prey_2v2_cotrain__seed0"
    assert sorted(p.name for p in run.glob("q_table_*.json")) == [f"q_table_{a}.json" for a in ("predator_0", "predator_1", "prey_0")]
    log = tmp_path / "log"
    result = CliRunner().invoke(main, ["deploy", str(run), "--agent", "predator_1", "--robot", "sim:predator_prey_2v2",
                                       "--steps", "40", "--speed", "10", "--log", str(log)])  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads((log / "summary.json").read_text())
    assert summary["simulated_robot"] == "predator_1" and summary["opponent_tables"] == ["predator_0", "prey_0"], summary
    with open(log / "deploy.csv") as f:
        assert {row["state"] for row in csv.DictReader(f)} <= set(PREDATOR_STATES)
    tables = {a: QTable.load(run / f"q_table_{a}.json") for a in ("predator_0", "prey_0")}
    fake = FakeRobobo("predator_prey_2v2", seed=0, driven="predator_1", tables=tables)
    dt, substeps = fake.world.scenario.physics.dt, fake.world.scenario.physics.substeps
    start = fake.world.poses.copy()
    for _ in range(20 * substeps):
        fake._step(dt)
    moved = np.linalg.norm(fake.world.poses[:, :2] - start[:, :2], axis=1)
    assert moved[0] > 0.05 and moved[2] > 0.05 and moved[1] < 1e-6, moved  # the tables drive; the wire sent nothing


def test_a_chase_on_the_fake_ends_where_the_environment_ends_the_driven_robots_episode():
    """With two prey, a predator's chase ends once both are caught, not at its first capture; a
    prey's ends when it is caught, whoever catches it."""

    def touch(fake, a, b):  # robot a's body against robot b's, one substep
        x, y = fake.world.robots[b].body.position
        fake.world.robots[a].body.position = (x + 0.1, y)
        fake._step(fake.world.scenario.physics.dt)

    fake = FakeRobobo("predator_prey_2v2", seed=0, driven="predator_1")
    assert fake.chase_end() is None
    touch(fake, 1, 2)
    assert len(fake.captured_at) == 1 and fake.chase_end() is None and fake.world.taken_out == {2}  # prey_1 still runs
    touch(fake, 1, 3)
    assert len(fake.captured_at) == 2 and fake.chase_end() == "every prey caught"
    fake = FakeRobobo("predator_prey_2v2", seed=0, driven="prey_0")
    touch(fake, 0, 3)  # the other prey caught
    assert fake.chase_end() is None and not fake.captured_at
    touch(fake, 1, 2)
    assert fake.chase_end() == "the fake robot was caught" and len(fake.captured_at) == 1
    assert fake.world.taken_out == {3}  # the wire's robot, caught, stays where the wire drives it


def test_deploy_until_capture_ends_at_the_fake_robots_first_capture(tmp_path):
    """The pursuit table's predator against a prey that stands still (a learning one without a
    table) catches it (in 60 to 150 steps in the fake's own loop, seeds 0 to 3); with
    --until-capture the run ends there."""
    import json

    from click.testing import CliRunner

    from marl_robobo.cli import main

    pursuit_table(tmp_path, "q_table.json", scenario="predator_prey_learning")
    result = CliRunner().invoke(main, ["deploy", str(tmp_path / "q_table.json"), "--robot", "sim:predator_prey_learning",
                                       "--until-capture", "--steps", "400", "--speed", "10", "--log", str(tmp_path / "log")])  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert summary["stopped_by"] == "every prey caught" and summary["simulated_captures"] == 1, summary
    assert summary["steps"] < 400 and summary["steps_to_capture"] is not None  # (in the fake's time, which a busy loop lags)


def robobopy_connect(rob, timeout: float = 10.0) -> None:
    """``rob.connect()``, around robobopy 1.5's race (see :func:`~marl_robobo.robot.real.wait_connected`)."""
    thread = threading.Thread(target=rob.connect, daemon=True)
    thread.start()
    assert wait_connected(rob.rem, thread, timeout), "robobopy's connect() did not connect"
    thread.join(timeout)
    assert not thread.is_alive(), "robobopy's connect() did not return"


def test_robobopys_own_client_connects_moves_and_reads(fake_factory):
    from robobopy.utils.IR import IR

    fake = fake_factory(speed=1.0)
    rob = robobopy.Robobo("127.0.0.1", robot_id=fake.robot_id)
    robobopy_connect(rob)
    try:
        deadline = time.monotonic() + 3
        while not rob.readAllIRSensor() and time.monotonic() < deadline:
            time.sleep(0.05)
        irs = rob.readAllIRSensor()
        assert set(irs) == {ir.value for ir in IR} and all(isinstance(v, int) for v in irs.values())
        pose = fake.pose
        rob.moveWheelsByTime(40, 40, 1.0)  # blocking: returns on the robot's UNLOCK-MOVE
        (sent, ends), = fake.unlocks
        dt = fake.world.scenario.physics.dt
        assert ends - 0.1 - 1e-9 <= sent < ends - 0.1 + dt  # 100 ms before the move ends, to a physics substep
        time.sleep(0.3)
        moved = np.hypot(fake.pose[0] - pose[0], fake.pose[1] - pose[1])
        assert moved > 0.05 and fake.commands[-1][1:] == (40, 40, 1.0)
    finally:
        rob.disconnect()


def test_the_adapter_reads_statuses_and_frames_with_their_ages(fake_factory):
    fake = fake_factory(speed=1.0)
    robot = connect(fake, camera=True)
    try:
        frame = first_frame(robot)
        assert frame is not None and frame.shape == (48, 64, 3) and frame.dtype == np.uint8
        assert robot.frame_age() < 2.0 and robot.link_age() < 2.0 and np.isfinite(robot.ir_age())
        assert len(robot.read_irs()) == 8 and max(robot.read_irs()) > 0
        robot.drive(30, -30, 0.4)
        assert fake.wait_for(lambda: fake.commands and fake.commands[-1][1:] == (30, -30, 0.4)), fake.commands[-1:]
    finally:
        robot.close()


def test_the_video_stream_delivers_the_blob_the_world_renders(fake_factory, make_scenario):
    # A profile without JPEG: the stream's own JPEG leaves every blob as the world renders it.
    sc = make_scenario('[[cylinders]]\nx = 1.5\ny = 1.1\nradius = 0.05\ncolour = "green"',
                       robots='[[robots]]\nname = "r"\nstart = { x = 1.0, y = 1.0, heading_deg = 0 }')  # fmt: skip
    rendered = World(sc, seed=0)
    rendered.reset()
    detector = BlobDetector(("green",))
    fake = fake_factory(scenario=sc, profile="nominal", speed=1.0)
    robot = connect(fake, camera=True)
    try:
        streamed = first_frame(robot)
        assert streamed is not None and not np.array_equal(streamed, rendered.camera_frame(0))  # it went through JPEG
        blob = detector.detect(rendered.camera_frame(0))["green"]
        assert blob is not None and detector.detect(streamed)["green"] == blob
    finally:
        robot.close()


def test_the_adapter_connects_when_the_handshake_beats_robobopy(fake_factory, monkeypatch):
    """robobopy's race, forced: its main thread stalls for a second after starting the socket's
    thread (as on a loaded computer), so the handshake is over before it marks the link
    CONNECTING. Its own connect() would wait forever; the adapter connects and reads."""
    import robobopy.remotelib

    def stalled_print(*args, **kwargs):
        if args and args[0] == "Connecting":
            time.sleep(1.0)

    monkeypatch.setattr(robobopy.remotelib, "print", stalled_print, raising=False)
    robot = connect(fake_factory(speed=1.0))
    try:
        deadline = time.monotonic() + 3
        while not np.isfinite(robot.ir_age()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(robot.read_irs()) == 8 and np.isfinite(robot.ir_age())
    finally:
        robot.close()


def test_connecting_to_nothing_is_a_clear_error():
    robot = RealRobobo("127.0.0.1", free_robot_id(), timeout=1.0, camera=False)
    with pytest.raises(RobotLinkError, match="no Robobo answered"):
        robot.connect()


def test_phone_sized_frames_reach_the_table_as_the_simulated_camera_saw_them(fake_factory, make_scenario):
    """The fake robot streams 480 x 640 portrait frames of an 80 degree camera, as a phone
    does. Told the phone's field of view, the controller finds the state the simulated frame
    gives (food close on the left); taking the phone for the simulated 60 degrees, it would see
    the food smaller, and far."""
    sc = make_scenario('[[cylinders]]\nx = 1.8\ny = 1.28\nradius = 0.05\ncolour = "green"', arena="width = 3.0\nlength = 2.0",
                       robots='[[robots]]\nname = "r"\nstart = { x = 1.0, y = 1.0, heading_deg = 0 }')  # fmt: skip
    fake = fake_factory(scenario=sc, profile="nominal", speed=1.0, frame_size=(480, 640), fov_deg=80.0)
    robot = connect(fake, camera=True)
    try:
        streamed = first_frame(robot)
    finally:
        robot.close()
    assert streamed is not None and streamed.shape == (640, 480, 3)
    env = ForagingEnv()
    table = QTable("foraging", env.task.states, [a.name for a in env.task.actions], np.zeros((len(env.task.states), len(env.task.actions))))
    simulated = TableController(table).decide(np.zeros(8), fake.world.camera_frame(0)).state_name
    assert simulated == "target_close_left", simulated
    assert TableController(table, camera_fov=80.0).decide(np.zeros(8), streamed).state_name == simulated
    assert TableController(table).decide(np.zeros(8), streamed).state_name == "target_far_left"
    with pytest.raises(CameraMismatch, match="sees less"):  # a phone narrower than the camera the table saw through
        TableController(table, camera_fov=50.0)


def test_the_fakes_phone_frames_carry_the_profiles_pixel_noise_scaled_to_their_pixels():
    """robobo_hardware gives pixel noise of std 3 per simulated pixel. On 480 x 640 frames of an
    80 degree phone, a simulated pixel spans about 5 phone pixels across: the noise is that much
    stronger per phone pixel, and matched down to the camera it is the profile's again."""
    fake = FakeRobobo("foraging", frame_size=(480, 640), fov_deg=80.0)
    phone, blur, noise = fake._phone
    clean = cv2.GaussianBlur(phone.render(fake.world.poses, fake.world.scene)[0], (0, 0), blur)
    frames = [fake._frame() for _ in range(3)]
    assert not np.array_equal(frames[0], frames[1]) or not np.array_equal(frames[1], frames[2])  # fresh noise
    spec, std = fake.world.camera.spec, fake.profile.camera.pixel_noise
    per_phone_pixel = (frames[0].astype(float) - clean).std()
    assert 4 * std < per_phone_pixel < 6 * std
    matched = (match_camera(frames[0], spec, 80.0).astype(float) - match_camera(clean, spec, 80.0)).std()
    assert 0.8 * std < matched < 1.1 * std  # saturation at 0 and 255 takes a little off
    quiet = FakeRobobo("foraging", profile="nominal", frame_size=(480, 640), fov_deg=80.0)
    assert np.array_equal(quiet._frame(), quiet._frame())


def test_the_fake_robot_counts_the_food_it_eats_from_its_first_wheel_command():
    """Food is eaten by the fake's real world (the robot's body on an item, a physics step);
    deploy's summary counts it and the control steps from the first command to the last item."""
    fake = FakeRobobo("foraging", seed=0)
    dt, period = fake.world.scenario.physics.dt, 0.2
    assert food_summary(fake, period) == {"simulated_food_eaten": 0, "simulated_food": 7, "steps_to_all_food": None}
    fake._step(dt)
    fake.first_move_at = fake.world.time  # as the first MOVE message sets it
    for eaten, (x, y) in enumerate(fake.world.food_positions, start=1):
        fake.world.robots[0].body.position = (float(x), float(y))
        fake._step(dt)
        assert len(fake.eaten_at) == eaten and fake.world.food_left == 7 - eaten
        if eaten < 7:
            assert food_summary(fake, period)["steps_to_all_food"] is None
    assert food_summary(fake, period) == {"simulated_food_eaten": 7, "simulated_food": 7,
                                           "steps_to_all_food": pytest.approx(7 * dt / period, abs=0.005)}  # fmt: skip


def test_the_fake_robot_at_rest_stays_where_it_is(fake_factory):
    """robobo_hardware's random pushes stand for the wheels' slip: a robot whose wheels are
    stopped is held by its motors, and its pose does not drift while it waits."""
    fake = fake_factory(profile="robobo_hardware")
    start = fake.pose
    steps = fake.steps
    assert fake.wait_for(lambda: fake.steps >= steps + 60, timeout=10.0)  # 2 s of the robot's time
    assert fake.pose == start


def test_deploy_on_a_fake_phones_frames_runs_from_the_command_line(tmp_path):
    import json

    from click.testing import CliRunner

    from marl_robobo.cli import main

    env = ForagingEnv()
    values = np.zeros((len(env.task.states), len(env.task.actions)))
    values[:, [a.name for a in env.task.actions].index("up_left")] = 1.0  # circles: food comes into view
    QTable("foraging", env.task.states, [a.name for a in env.task.actions], values).save(tmp_path / "q_table.json")
    command = ["deploy", str(tmp_path / "q_table.json"), "--robot", "sim:foraging", "--frame-size", "480x640", "--camera-fov", "80",
               "--steps", "40", "--speed", "10", "--log", str(tmp_path / "log"), "--overwrite"]  # fmt: skip
    result = CliRunner().invoke(main, command)
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert summary["outcome"] == "finished" and summary["steps"] == 40 and summary["camera_fov_deg"] == 80.0
    assert summary["camera_tilt_deg"] == 10.0 and "the table's camera looks 10 degrees down; tilt the phone as much" in result.output
    assert summary["simulated_food"] == 7 and 0 <= summary["simulated_food_eaten"] <= 7
    with open(tmp_path / "log" / "deploy.csv") as f:
        assert any(row["state"].startswith("target_") for row in csv.DictReader(f))  # the food was seen
    # The fake's phone looks down by robobo_hardware's 2 degrees more than the table's camera: given, it is turned back.
    result = CliRunner().invoke(main, [*command, "--camera-tilt", "12"])
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert summary["camera_tilt_deg"] == 12.0 and summary["table_camera_tilt_deg"] == 10.0 and "tilt the phone" not in result.output
    # A landscape phone at the camera's 60 degrees sees no more than its view: a level one misses the floor.
    landscape = [*command[:5], "640x480", "--camera-fov", "60", *command[8:], "--camera-tilt", "0"]
    result = CliRunner().invoke(main, landscape)
    assert result.exit_code == 2 and "--camera-tilt" in result.output and "misses the bottom" in result.output, result.output


def test_a_deployed_table_avoids_obstacles_for_300_steps(fake_factory, tmp_path):
    fake = fake_factory()
    robot = connect(fake)
    run = Deployment(TableController(turn_away_table(tmp_path)), robot, tmp_path / "deploy.csv", Limits(clock=SPEED))
    try:
        run.run(300)
    finally:
        robot.close()
    assert run.steps == 300 and run.summary["stopped_by"] == "finished 300 steps"
    # A random walk there crashes about 65 times per 1000 steps (20 in 300); this table 1 in 1000 in the env.
    # On the fake robot's real-time clock the run differs with the machine's load: 0 to 2 crashes
    # in 64 runs on an idle machine and beside one to three busy loops; among a whole test suite's
    # processes, 4 once and 6 once (the control loop held back, it seems, long enough for the
    # robot to drive on blind).
    assert fake.crashes <= 8, fake.crashes
    assert run.summary["actions"]["forwards"] > 100 and len(run.summary["actions"]) >= 2  # it drives and turns
    with open(tmp_path / "deploy.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 300 and rows[-1]["step"] == "299" and {"state", "action", "ir_age", "latency_ms"} <= set(rows[0])


def test_a_deploy_log_is_drawn_as_a_figure_at_the_end_and_from_a_run_cut_off(tmp_path):
    """deploy writes deploy.png beside its log: the readings, the table's states in its order
    (those never seen kept), the wheel commands and the data ages with the limits that stop a
    run; a log cut off before its summary loads and draws too, and a folder without a log is a
    clear error."""
    import matplotlib.pyplot as plt

    from marl_robobo.analysis.deploy import load_deploy_log, plot_deploy
    from marl_robobo.robot.deploy import deploy

    log = tmp_path / "log"
    summary = deploy(turn_away_table(tmp_path), "sim:oa_obstacles", 30, log, speed=10.0)
    image = cv2.imread(str(log / "deploy.png"))
    assert image is not None and image.shape[0] > 500 and image.shape[1] > 500
    table, saved = load_deploy_log(log)
    assert len(table) == 30 and saved == summary
    fig = plot_deploy(table, saved, {"link_age": 0.5}, list(OA_STATES))
    ir, seen, wheels, ages, latency = fig.axes
    assert [t.get_text() for t in seen.get_yticklabels()] == list(OA_STATES)
    assert sum(len(c.get_offsets()) for c in seen.collections) == 30  # a point per step, in its action's colour
    assert len(ir.get_lines()) == 8 and [line.get_label() for line in wheels.get_lines()][:2] == ["left", "right"]
    assert any(list(line.get_ydata()) == [0.5, 0.5] for line in ages.get_lines())  # the link's limit, dashed
    assert "finished" in fig._suptitle.get_text() and "crash" in fig._suptitle.get_text()
    (log / "summary.json").unlink()
    (log / "deploy.csv").write_text("".join((log / "deploy.csv").read_text().splitlines(keepends=True)[:11]))
    table, saved = load_deploy_log(log)
    assert len(table) == 10 and saved == {}
    assert plot_deploy(table).axes[0].get_lines()[0].get_xdata().tolist() == list(range(10))
    with pytest.raises(FileNotFoundError, match="no deploy.csv in"):
        load_deploy_log(tmp_path)
    plt.close("all")


def test_a_dropped_link_stops_the_wheels_with_a_clear_error_and_keeps_the_log(fake_factory, tmp_path):
    fake = fake_factory()
    robot = connect(fake)
    run = Deployment(TableController(turn_away_table(tmp_path)), robot, tmp_path / "deploy.csv",
                     Limits(clock=SPEED, reconnects=1))  # fmt: skip
    errors = []

    def deploy():
        try:
            run.run(10_000)
        except (RobotLinkError, StaleData) as err:
            errors.append(err)

    thread = threading.Thread(target=deploy, daemon=True)  # a run that hangs must not hold the suite
    thread.start()
    # The link goes once the table drives: on a loaded machine a drop at a fixed time
    # (Faults.drop_after) can come before the first step.
    assert fake.wait_for(lambda: len(fake.commands) >= 5, timeout=30.0)
    fake.drop()
    thread.join(30.0)
    robot.close()
    assert not thread.is_alive() and len(errors) == 1, errors
    assert "link" in str(errors[0]) or "any status" in str(errors[0])
    # The robot's last timed move (two control periods) ends by itself on the robot's side, after
    # the drop; unless a stop had stilled the wheels before it: the watchdog's, when a loaded
    # machine stalls the control loop for two periods just before the link goes.
    time.sleep(2 * 0.2 / SPEED + 0.2)
    assert fake.at_rest and fake.world.robots[0].commands == (0, 0) and fake.stopped_at is not None
    *_, (_, left, right, _) = fake.commands
    assert fake.stopped_at >= fake.dropped_at or (left, right) == (0, 0), (fake.stopped_at, fake.dropped_at, fake.commands[-3:])
    assert max(duration for *_, duration in fake.commands) <= 2 * 0.2  # no move outlives two control periods
    with open(tmp_path / "deploy.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == run.steps > 0 and rows[-1]["step"] == str(run.steps - 1)


def test_the_drop_after_fault_closes_the_link_when_its_time_is_up(fake_factory):
    # Past the half second in which connect() may still be mending robobopy's handshake race
    # (wait_connected): a link dropped inside it never connects, and the test would see that.
    fake = fake_factory(faults=Faults(drop_after=1.5))
    connecting = time.monotonic()
    robot = connect(fake)
    try:
        assert fake.wait_for(lambda: fake.dropped_at is not None, timeout=10.0)
        assert fake.dropped_at >= connecting + 1.5
        # Until the client sees the link gone: on a loaded machine its thread can take seconds.
        deadline = time.monotonic() + 10.0
        with pytest.raises(RobotLinkError):
            while time.monotonic() < deadline:
                robot.drive(10, 10, 0.2)
                time.sleep(0.02)
    finally:
        robot.close()


def test_the_fake_robot_knows_when_its_wheels_came_to_rest_by_a_stop_or_by_a_moves_end(fake_factory):
    fake = fake_factory(speed=1.0)
    robot = connect(fake)
    try:
        assert fake.at_rest and fake.stopped_at is None
        robot.drive(40, 40, 10.0)
        assert fake.wait_for(lambda: not fake.at_rest)
        sent = time.monotonic()
        robot.stop()  # a stop while the wheels turn
        assert fake.wait_for(lambda: fake.at_rest) and fake.stopped_at >= sent
        robot.drive(40, -40, 0.2)
        assert fake.wait_for(lambda: not fake.at_rest)
        sent = time.monotonic()
        assert fake.wait_for(lambda: fake.at_rest)  # the timed move ends by itself
        assert fake.stopped_at >= sent and fake.world.robots[0].commands == (0, 0)
    finally:
        robot.close()


def test_a_step_on_stale_ir_is_refused(fake_factory, tmp_path):
    fake = fake_factory(faults=Faults(stop_irs_after=1.5))
    robot = connect(fake)
    # The statuses stop 1.5 s after connecting: the first must have come by then, even on a loaded machine.
    assert fake.wait_for(lambda: np.isfinite(robot.ir_age()), timeout=1.5), "no IR status came"
    run = Deployment(TableController(turn_away_table(tmp_path)), robot, None, Limits(clock=SPEED, max_ir_age=1.0))
    try:
        with pytest.raises(StaleData, match="an IR status is .* old"):
            run.run(10_000)
    finally:
        robot.close()
    assert fake.wait_for(lambda: fake.commands[-1][1:3] == (0, 0))  # the wheels were stopped


def test_sigint_stops_the_motors(tmp_path):
    turn_away_table(tmp_path)
    command = [sys.executable, "-m", "marl_robobo", "deploy", str(tmp_path), "--robot", "sim:oa_walls", "--steps",
               "100000", "--speed", "2", "--log", str(tmp_path / "log")]  # fmt: skip
    # Ctrl-C as from a terminal: a test runner's worker may ignore SIGINT, and a child inherits that.
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1"},
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not (tmp_path / "log" / "deploy.csv").exists() or (tmp_path / "log" / "deploy.csv").stat().st_size < 500:
            assert time.monotonic() < deadline and process.poll() is None, process.stderr.read() if process.poll() else ""
            time.sleep(0.1)
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert "interrupted (Ctrl-C): wheels stopped" in out and "last_wheel_command: [0, 0]" in out
    assert cv2.imread(str(tmp_path / "log" / "deploy.png")) is not None  # the interrupted run's figure, drawn after the stop


def test_fake_robobo_names_a_port_in_use(fake_factory):
    from click.testing import CliRunner

    from marl_robobo.cli import main

    fake = fake_factory()
    result = CliRunner().invoke(main, ["fake-robobo", "--robot-id", str(fake.robot_id)])
    assert result.exit_code == 1 and f"cannot serve on 127.0.0.1:{fake.port}" in result.output


def test_a_run_is_deployed_as_its_protocol_evaluates_it_unless_told_an_epsilon(tmp_path):
    import json

    from click.testing import CliRunner

    from marl_robobo.cli import main

    turn_away_table(tmp_path)
    (tmp_path / "config.json").write_text('{"protocol": {"evaluation": {"epsilon": 0.9}}}')
    log = tmp_path / "log"
    command = ["deploy", str(tmp_path), "--robot", "sim:oa_walls", "--steps", "60", "--speed", "20", "--log", str(log)]
    runs = {}
    for name, extra in {"protocol's": [], "greedy": ["--epsilon", "0", "--overwrite"]}.items():
        result = CliRunner().invoke(main, [*command, *extra])
        assert result.exit_code == 0, result.output
        runs[name] = (result.output, json.loads((log / "summary.json").read_text()))
        assert runs[name][1]["outcome"] == "finished" and runs[name][1]["steps"] == 60, runs[name][1]
    output, dithering = runs["protocol's"]
    assert "dithering at --epsilon 0.9, as this run's protocol evaluates its table" in output and dithering["epsilon"] == 0.9
    output, greedy = runs["greedy"]
    assert "dithering" not in output and greedy["epsilon"] == 0.0
    # The turn-away table drives forwards in the open; dithering at 0.9 of the steps seldom does.
    forwards = {name: summary["actions"].get("forwards", 0) / summary["steps"] for name, summary in (("greedy", greedy), ("dithering", dithering))}
    assert forwards["greedy"] > forwards["dithering"] + 0.15, forwards
    # A folder that holds a log keeps it: another run there is refused, before anything starts.
    result = CliRunner().invoke(main, command)
    assert result.exit_code == 2 and "--log" in result.output and "already holds a deploy log" in result.output, result.output
    assert json.loads((log / "summary.json").read_text()) == greedy
