"""The paper's state tables on hand-placed scenes, read through the real sensors."""

import math

import pytest

from marl_robobo.sim import BlobDetector, World
from marl_robobo.tasks.perception import BlobStates, IRStates
from marl_robobo.tasks.single import (
    FORAGING_REWARDS,
    FORAGING_SEARCH_REWARDS,
    FORAGING_SEARCH_STATES,
    FORAGING_STATES,
    OA_REWARDS,
    OA_STATES,
    Foraging,
    ObstacleAvoidance,
)

OA = ObstacleAvoidance()


def box_at(bearing_deg: float, distance: float, size: float = 0.08) -> str:
    """A box whose centre lies ``distance`` m from the robot at (1, 1), heading 0, at a bearing."""
    b = math.radians(bearing_deg)
    x, y = 1.0 + distance * math.cos(b), 1.0 + distance * math.sin(b)
    return f"[[boxes]]\nx = {x}\ny = {y}\nwidth = {size}\nlength = {size}\nangle_deg = {bearing_deg}\n"


def oa_state(make_scenario, body: str, task: ObstacleAvoidance = OA) -> str:
    world = World(make_scenario(body), seed=0)
    world.reset()
    return task.states[task.state(world.ir().readings[0], None, {})]


@pytest.mark.parametrize(
    "bearing, distance, expected",
    [
        (0, 0.2, "object_front"),
        (30, 0.18, "object_left"),
        (-30, 0.18, "object_right"),
        (60, 0.16, "object_left"),
        (-60, 0.16, "object_right"),
        (150, 0.21, "object_back_left"),
        (-150, 0.21, "object_back_right"),
        (180, 0.22, "object_back_left_and_right"),
    ],
)
def test_obstacle_avoidance_states(make_scenario, bearing, distance, expected):
    assert oa_state(make_scenario, box_at(bearing, distance)) == expected


def test_nothing_detected_in_free_space(make_scenario):
    assert oa_state(make_scenario, box_at(0, 0.6)) == "nothing"


def test_obstacles_on_both_sides_count_as_front(make_scenario):
    assert oa_state(make_scenario, box_at(30, 0.18) + box_at(-30, 0.18)) == "object_front"


@pytest.mark.parametrize(
    "priority, front, back, expected",
    [
        ("front", 0.2, 0.22, "object_front"),
        ("stronger", 0.2, 0.22, "object_back_left_and_right"),  # the one behind is nearer
        ("stronger", 0.18, 0.24, "object_front"),  # the one ahead is nearer
    ],
)
def test_wedged_between_obstacles_ahead_and_behind(make_scenario, priority, front, back, expected):
    task = ObstacleAvoidance(ir=IRStates(priority=priority))
    assert oa_state(make_scenario, box_at(0, front) + box_at(180, back), task) == expected


def test_unknown_priority_is_refused():
    with pytest.raises(ValueError, match="priority must be one of"):
        IRStates(priority="nearest")


def test_reward_tables_are_the_papers():
    assert dict(zip(OA_STATES, OA_REWARDS)) == {
        "object_front": -1, "object_left": -1, "object_right": -1, "object_back_left": -1,
        "object_back_right": -1, "object_back_left_and_right": -1, "nothing": 1,
    }  # fmt: skip
    assert dict(zip(FORAGING_STATES, FORAGING_REWARDS)) == {
        "target_far_left": 5, "target_far_centre": 5, "target_far_right": 5, "target_close_left": 10,
        "target_close_centre": 10, "target_close_right": 10, "object_front": -10, "object_left": -10,
        "object_right": -10, "nothing_last_seen_left": -1, "nothing_last_seen_right": -1, "nothing": -5,
    }  # fmt: skip


def test_unknown_sensor_names_are_refused():
    with pytest.raises(ValueError, match="unknown IR sensor"):
        IRStates(front=("Nose",))


def foraging_state(make_scenario, x: float, y: float, memory: dict | None = None, radius: float = 0.03, task=None) -> str:
    food = f'[[cylinders]]\nx = {x}\ny = {y}\nradius = {radius}\nheight = 0.06\ncolour = "green"\n'
    world = World(make_scenario(food + "[camera]\ntilt_deg = 10\n"), seed=0)
    world.reset()
    task = Foraging() if task is None else task
    blob = world.blobs(0, BlobDetector(("green",)))["green"]
    return task.states[task.state(world.ir().readings[0], blob, {} if memory is None else memory)]


@pytest.mark.parametrize(
    "x, y, expected",
    [
        (1.8, 1.0, "target_far_centre"),
        (1.8, 1.35, "target_far_left"),
        (1.8, 0.65, "target_far_right"),
        (1.3, 1.0, "target_close_centre"),
        (1.3, 1.1, "target_close_left"),
        (1.3, 0.9, "target_close_right"),
    ],
)
def test_foraging_target_states(make_scenario, x, y, expected):
    assert foraging_state(make_scenario, x, y) == expected


def test_foraging_remembers_where_the_target_was_last_seen(make_scenario):
    memory = {}
    assert foraging_state(make_scenario, 1.8, 1.35, memory) == "target_far_left"
    assert foraging_state(make_scenario, 0.3, 1.0, memory) == "nothing_last_seen_left"  # behind the robot now
    assert foraging_state(make_scenario, 0.3, 1.0) == "nothing"


def test_last_seen_can_expire_after_a_number_of_steps(make_scenario):
    """By default "last seen" lasts until the next sighting; with ``last_seen_steps=k`` it lasts
    k steps without the target in view, and then the robot is in "nothing"."""
    memory, forever = {}, {}
    task = Foraging(last_seen_steps=3)
    assert foraging_state(make_scenario, 1.8, 1.35, memory, task=task) == "target_far_left"
    assert foraging_state(make_scenario, 1.8, 0.65, forever) == "target_far_right"
    behind = [foraging_state(make_scenario, 0.3, 1.0, memory, task=task) for _ in range(5)]
    assert behind == ["nothing_last_seen_left"] * 3 + ["nothing"] * 2
    assert [foraging_state(make_scenario, 0.3, 1.0, forever) for _ in range(5)] == ["nothing_last_seen_right"] * 5
    assert foraging_state(make_scenario, 1.8, 0.65, memory, task=task) == "target_far_right"  # a sighting starts it again
    assert foraging_state(make_scenario, 0.3, 1.0, memory, task=task) == "nothing_last_seen_right"


def test_searching_takes_over_from_nothing_after_a_number_of_steps(make_scenario):
    """With ``search_steps=k``, "nothing" becomes "nothing_searching" once the target has been
    out of view for more than k steps, or was never seen in k; a sighting starts it again, and
    an obstacle still wins over it."""
    task = Foraging(last_seen_steps=2, search_steps=4)
    memory = {}
    assert foraging_state(make_scenario, 1.8, 1.35, memory, task=task) == "target_far_left"
    behind = [foraging_state(make_scenario, 0.3, 1.0, memory, task=task) for _ in range(6)]
    assert behind == ["nothing_last_seen_left"] * 2 + ["nothing"] * 2 + ["nothing_searching"] * 2
    assert foraging_state(make_scenario, 1.8, 0.65, memory, task=task) == "target_far_right"
    assert foraging_state(make_scenario, 0.3, 1.0, memory, task=task) == "nothing_last_seen_right"
    never = {}
    assert [foraging_state(make_scenario, 0.3, 1.0, never, task=task) for _ in range(5)] == ["nothing"] * 4 + ["nothing_searching"]
    world = World(make_scenario(box_at(0, 0.2)), seed=0)
    world.reset()
    assert task.states[task.state(world.ir().readings[0], None, never)] == "object_front"
    assert task.states == FORAGING_SEARCH_STATES and task.state_rewards == FORAGING_SEARCH_REWARDS
    assert dict(zip(task.states, task.state_rewards)) == {**dict(zip(FORAGING_STATES, FORAGING_REWARDS)), "nothing_searching": -5}


def test_foraging_object_states_come_from_the_ir(make_scenario):
    world = World(make_scenario(box_at(0, 0.2)), seed=0)
    world.reset()
    task = Foraging()
    assert task.states[task.state(world.ir().readings[0], None, {})] == "object_front"


def test_blob_thresholds():
    states = BlobStates(close_area=0.05)
    from marl_robobo.sim.vision import Blob

    blob = Blob("green", cx=10, cy=10, area=200, bbox=(0, 0, 10, 10), frame_width=64, frame_height=48)
    assert states.side(blob).name == "LEFT" and states.close(blob)


def test_an_obstacle_ahead_can_outrank_food_in_view():
    """The paper's table tells a robot facing a wall about food beyond it; the named option
    tells it about the wall."""
    import numpy as np

    from marl_robobo.sim.vision import Blob
    from marl_robobo.tasks.perception import BlobStates, IRStates, target_state

    ir = IRStates(threshold=8.0)
    from marl_robobo.sim.geometry import IR_NAMES

    readings = np.zeros(8)
    readings[IR_NAMES.index("FrontC")] = 50.0  # an obstacle close ahead
    blob = Blob("green", cx=32.0, cy=24.0, area=20, bbox=(28, 20, 8, 8), frame_width=64, frame_height=48)  # far, centre
    paper, memory = target_state(ir, BlobStates(), readings, blob, {}), {}
    wall_first = target_state(ir, BlobStates(), readings, blob, memory, "obstacle_ahead")
    assert paper in (0, 1, 2) and wall_first == 6 and memory["last_seen"] is not None
    assert target_state(ir, BlobStates(), np.zeros(8), blob, {}, "obstacle_ahead") == paper  # nothing ahead: the food
    corner = np.zeros(8)
    corner[IR_NAMES.index("FrontLL")] = 180.0  # pressed against a wall at the front-left corner
    assert target_state(ir, BlobStates(), corner, blob, {}) == paper
    assert target_state(ir, BlobStates(), corner, blob, {}, "obstacle_ahead") == 7  # object_left


def test_side_memory_tells_free_space_from_an_obstacle_just_turned_away_from():
    import numpy as np

    from marl_robobo.sim.geometry import IR_NAMES
    from marl_robobo.tasks.perception import IRStates
    from marl_robobo.tasks.single import ObstacleAvoidance, oa_task_states

    states, rewards = oa_task_states(2)
    task = ObstacleAvoidance(ir=IRStates(threshold=8.0), side_memory=2, states=states, state_rewards=rewards)
    left, free = np.zeros(8), np.zeros(8)
    left[IR_NAMES.index("FrontL")] = 50.0
    memory = {}
    seen = [states[task.state(r, None, memory)] for r in (left, free, free, free)]
    assert seen == ["object_left", "nothing_object_was_left", "nothing_object_was_left", "nothing"]
    paper = ObstacleAvoidance(ir=IRStates(threshold=8.0))
    assert [paper.states[paper.state(r, None, {})] for r in (left, free)] == ["object_left", "nothing"]
    assert len(states) == 9 and rewards[-2:] == (1.0, 1.0)
    assert task.bad_decision(7, paper.actions[1]) and not task.bad_decision(7, paper.actions[2])  # up_left turns back into it


def wall_behind(distance: float, tilt_deg: float) -> str:
    """A 60 cm wall across the robot's back, ``distance`` m behind it, its left end turned
    towards the robot by a negative tilt and its right end by a positive one."""
    return f"[[boxes]]\nx = {1.0 - distance}\ny = 1.0\nwidth = 0.02\nlength = 0.6\nangle_deg = {tilt_deg}\n"


@pytest.mark.parametrize("tilt, expected", [(-20, "object_back_both_left_nearer"), (-10, "object_back_both_left_nearer"),
                                            (10, "object_back_both_right_nearer"), (20, "object_back_both_right_nearer")])  # fmt: skip
def test_split_back_tells_which_side_of_a_wall_behind_is_nearer(make_scenario, tilt, expected):
    split = ObstacleAvoidance(split_back=True)
    assert oa_state(make_scenario, wall_behind(0.2, tilt), split) == expected
    assert oa_state(make_scenario, wall_behind(0.2, tilt)) == "object_back_left_and_right"  # the paper's state
    # the other states are the paper's
    assert oa_state(make_scenario, box_at(150, 0.21), split) == "object_back_left"
    assert oa_state(make_scenario, box_at(0, 0.2), split) == "object_front"


def test_split_back_adds_one_state_after_the_others_and_masks_reversing_there():
    from marl_robobo.tasks.single import OA_SPLIT_BACK_STATES

    split = ObstacleAvoidance(split_back=True, mask_reverse_behind=True)
    assert split.states == (*OA_STATES[:5], OA_SPLIT_BACK_STATES[0], "nothing", OA_SPLIT_BACK_STATES[1])
    assert split.state_rewards == (*OA_REWARDS, -1)
    both = ObstacleAvoidance(split_back=True, side_memory=3)
    assert both.states[-3:] == ("nothing_object_was_left", "nothing_object_was_right", OA_SPLIT_BACK_STATES[1])
    actions = {a.name: i for i, a in enumerate(split.actions)}
    for state in (5, 7):
        allowed = {a.name for a, ok in zip(split.actions, split.action_mask[state]) if ok}
        assert allowed == {"forwards", "up_left", "up_right"}
    # reversing towards the nearer side is the bad decision, as in "object back left" and "right"
    assert split.bad_decision(5, split.actions[actions["back_left"]]) and not split.bad_decision(5, split.actions[actions["back_right"]])
    assert split.bad_decision(7, split.actions[actions["back_right"]]) and not split.bad_decision(7, split.actions[actions["back_left"]])
    assert not split.bad_decision(7, split.actions[actions["up_left"]])


def test_turn_memory_tells_the_states_behind_apart_by_the_last_turn():
    import numpy as np

    from marl_robobo.sim.geometry import IR_NAMES
    from marl_robobo.tasks.actions import MOVE_ACTIONS, turn_of

    task = ObstacleAvoidance(ir=IRStates(threshold=8.0), turn_memory=True)
    assert len(task.states) == 13 and task.state_rewards == (*OA_REWARDS, *[-1] * 6)
    behind, ahead = np.zeros(8), np.zeros(8)
    behind[IR_NAMES.index("BackL")] = 50.0
    ahead[IR_NAMES.index("FrontC")] = 50.0
    turns = {a.name: turn_of(a) for a in MOVE_ACTIONS}
    assert turns == {"forwards": 0, "up_left": 1, "up_right": -1, "back_left": -1, "back_right": 1, "backwards": 0}
    seen = {name: task.states[task.state(behind, None, {"turn": turn})] for name, turn in turns.items()}
    assert seen == {"forwards": "object_back_left", "backwards": "object_back_left",
                    "up_left": "object_back_left_turning_left", "back_right": "object_back_left_turning_left",
                    "up_right": "object_back_left_turning_right", "back_left": "object_back_left_turning_right"}  # fmt: skip
    assert task.states[task.state(behind, None, {})] == "object_back_left"  # nothing done yet
    assert task.states[task.state(ahead, None, {"turn": 1})] == "object_front"  # only the states behind
    # a turning state keeps its plain state's bad decision: reversing towards the obstacle
    back_left = next(a for a in MOVE_ACTIONS if a.name == "back_left")
    assert task.bad_decision(task.states.index("object_back_left_turning_right"), back_left)
    assert not task.bad_decision(task.states.index("object_back_right_turning_right"), back_left)
