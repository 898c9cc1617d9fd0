"""Scenario files: every built-in one loads and runs; every bad input is a clear error."""

import numpy as np
import pytest

from marl_robobo.sim import ScenarioError, World, builtin_scenarios, load_scenario, parse_scenario

GOOD = """
name = "ok"
[arena]
width = 2.0
length = 2.0
[[robots]]
name = "r"
"""


@pytest.mark.parametrize("name", builtin_scenarios())
def test_every_builtin_scenario_loads_and_runs(name):
    sc = load_scenario(name)
    world = World(sc, seed=0)
    world.reset()
    for i in range(len(world.robots)):
        world.set_wheels(i, 50, 40)
    for _ in range(20):
        world.step()
    assert world.ir().readings.shape == (len(sc.robots), 8)
    assert world.camera_frames().shape == (len(sc.robots), sc.camera.height, sc.camera.width, 3)


def test_paper_arenas_are_shipped():
    names = set(builtin_scenarios())
    assert {"oa_walls", "oa_obstacles", "oa_maze", "foraging", "predator_prey"} <= names
    assert load_scenario("foraging").food.count == 7
    assert len(load_scenario("predator_prey").robots) == 2
    assert load_scenario("oa_maze").maze and load_scenario("oa_obstacles").boxes


def test_load_by_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD)
    assert load_scenario(path).name == "ok"
    assert load_scenario(str(path)).source == str(path)


def test_unknown_name_lists_the_builtins():
    with pytest.raises(KeyError, match="oa_walls"):
        load_scenario("no_such_scenario")


def test_records_are_frozen():
    sc = parse_scenario(GOOD)
    with pytest.raises(AttributeError):
        sc.arena.width = 3.0


@pytest.mark.parametrize(
    "text, key, expected",
    [
        (GOOD.replace("width = 2.0\n", ""), "arena.width", "missing"),
        (GOOD + "[camera]\nfov = 60\n", "camera.fov", "no such key"),
        (GOOD.replace("width = 2.0", 'width = "wide"'), "arena.width", "a number"),
        (GOOD.replace("width = 2.0", "width = -2.0"), "arena.width", "> 0"),
        (GOOD + "[food]\ncount = 2.5\n", "food.count", "an integer"),
        (GOOD + "[ir]\nresponse = \"magic\"\n", "ir.response", "one of 'simulation', 'hardware'"),
        (GOOD + "[[boxes]]\nx = 1.9\ny = 1.0\nwidth = 0.4\nlength = 0.2\n", "boxes[0]", "fully inside"),
        (GOOD + "[[cylinders]]\nx = 1.0\ny = 1.0\nradius = -0.1\n", "cylinders[0].radius", "> 0"),
        (GOOD + "[food]\ncount = 5000\n", "food.count", "fits on the free floor"),
        (GOOD.replace('name = "r"', 'name = "r"\ncolour = "mauve"'), "robots[0].colour", "a colour name"),
        (GOOD.replace('name = "r"', 'name = "r"\nstart = { x = 0.01, y = 1.0 }'), "robots[0].start", "free inside"),
        (GOOD + '[[robots]]\nname = "r"\n', "robots[1].name", "no other robot"),
        (GOOD + "[physics]\ndt = 0.5\ncontrol_step = 0.2\n", "physics.dt", "no longer than"),
        (GOOD + "[arena\n", "<file>", "valid TOML"),
        ('name = "x"\n[arena]\nwidth = 1.0\nlength = 1.0\n', "robots", "missing"),
        (GOOD.replace("width = 2.0", "width = 10000.0"), "arena.width", "at most 50 m"),
        (GOOD.replace("length = 2.0", "length = 0.1"), "arena.length", "room for a robot"),
        (GOOD + "[food]\ncount = 1\nradius = 3.0\n", "food.radius", "fit in the 2 x 2 m arena"),
        (GOOD + "[[maze]]\nx1 = 1.0\ny1 = 1.0\nx2 = 1.0\ny2 = 1.0\n", "maze[0]", "two different ends"),
        (GOOD.replace('name = "r"', 'name = "r"\nstart = { x = 1.0, y = 1.0 }') + '[[robots]]\nname = "s"\nstart = { x = 1.05, y = 1.0 }\n',
         "robots[1].start", "clear of robots[0] (r)"),
    ],
)
def test_bad_input_names_the_file_the_key_and_the_expectation(text, key, expected):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "bad.toml")
    message = str(err.value)
    assert message.startswith(f"bad.toml: {key}: expected") and expected in message, message


def test_angles_are_degrees_in_files_and_radians_in_records():
    sc = parse_scenario(GOOD.replace('name = "r"', 'name = "r"\nstart = { x = 1.0, y = 1.0, heading_deg = 90 }'))
    assert sc.robots[0].start.heading == pytest.approx(np.pi / 2)
    assert sc.camera.fov == pytest.approx(np.radians(60))


def test_the_simulator_imports_no_rl_api():
    import ast
    from pathlib import Path

    import marl_robobo.sim

    for path in Path(marl_robobo.sim.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not any(n.split(".")[0] in ("gymnasium", "pettingzoo") for n in names), path.name


def test_a_file_that_is_not_utf8_is_named(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace('"ok"', '"caf\xe9"').encode("latin-1"))
    with pytest.raises(ScenarioError, match=rf"{path}: <file>: expected UTF-8 text, got 'byte 0xe9 at offset \d+'"):
        load_scenario(path)


def test_a_huge_arena_builds_its_coverage_grid_at_once():
    from marl_robobo.tasks.coverage import Coverage

    sc = parse_scenario(GOOD.replace("width = 2.0", "width = 50.0").replace("length = 2.0", "length = 50.0"))
    assert Coverage(sc).free.shape == (500, 500) and Coverage(sc).free.all()
