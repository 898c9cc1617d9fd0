"""Procedural maps: their guarantees over many seeds, the same seed giving the same map, a
fresh map at every reset, held-out seeds never drawn in training, and clear errors."""

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner

from marl_robobo.sim import World, load_scenario
from marl_robobo.sim.mapgen import HELD_OUT_START, fixed_map, held_out_maps, map_problems
from marl_robobo.sim.scenario import CylinderSpec, MazeWallSpec, ScenarioError, parse_scenario


@pytest.mark.parametrize(("name", "seeds"), [("gen_open", 800), ("gen_foraging", 400), ("gen_clutter", 300)])
def test_every_map_keeps_the_guarantees(name, seeds):
    """Inside the arena, gaps of at least min_gap, one reachable floor: over many seeds."""
    template = load_scenario(name)
    counts = []
    for seed in range(seeds):
        scenario = fixed_map(template, seed)
        assert map_problems(scenario, template.generator.min_gap) == [], f"{name} map {seed}"
        counts.append(len(scenario.boxes) + len(scenario.cylinders) + len(scenario.maze))
    assert np.mean(counts) >= 4  # maps with something in them, and they differ
    assert len(set(counts)) > 1 or name != "gen_clutter"


def test_the_checks_catch_a_broken_map():
    template = fixed_map(load_scenario("gen_open"), 0)
    too_close = dataclasses.replace(template, cylinders=(CylinderSpec(x=1.0, y=1.0, radius=0.1), CylinderSpec(x=1.25, y=1.0, radius=0.1)), boxes=())
    assert any("apart" in p for p in map_problems(too_close, 0.32))
    # Four walls closing a room: the floor inside cannot be reached from outside.
    room = [MazeWallSpec(x1=a, y1=b, x2=c, y2=d, thickness=0.06) for a, b, c, d in
            ((1.0, 1.0, 2.0, 1.0), (2.0, 1.0, 2.0, 2.0), (2.0, 2.0, 1.0, 2.0), (1.0, 2.0, 1.0, 1.0))]  # fmt: skip
    closed = dataclasses.replace(template, cylinders=(), boxes=(), maze=tuple(room))
    assert any("regions" in p for p in map_problems(closed, 0.32))


def test_the_same_seed_gives_the_same_map_and_every_reset_a_fresh_one():
    template = load_scenario("gen_clutter")
    assert fixed_map(template, 17) == fixed_map(template, 17)
    assert fixed_map(template, 17) != fixed_map(template, 18)
    a, b = World(template, seed=5), World(template, seed=5)
    names_a, names_b = [], []
    for _ in range(4):
        a.reset()
        b.reset()
        names_a.append(a.scenario.name)
        names_b.append(b.scenario.name)
        assert a.scenario == b.scenario and np.array_equal(a.poses, b.poses)
    assert len(set(names_a)) == 4 and names_a == names_b


def test_training_never_draws_a_held_out_map():
    template = load_scenario("gen_open")
    world = World(template, seed=0)
    drawn = set()
    for _ in range(300):
        world.reset()
        drawn.add(int(world.scenario.name.split("#")[1]))
    assert max(drawn) < HELD_OUT_START
    held = held_out_maps(template, 20)
    assert {int(m.name.split("#")[1]) for m in held} == set(range(HELD_OUT_START, HELD_OUT_START + 20))
    assert all(m.generator is None for m in held)


def test_a_generated_env_covers_its_own_free_floor():
    from marl_robobo.envs.single_agent import ObstacleAvoidanceEnv

    env = ObstacleAvoidanceEnv(scenario="gen_clutter")
    env.reset(seed=1)
    first = env.coverage.free.sum()
    env.reset(seed=2)
    assert env.coverage.free.sum() != first  # rebuilt for the new map's obstacles
    assert env.describe()["map"].startswith("gen_clutter#")


@pytest.mark.parametrize(("text", "key"), [
    ("[generator]\nposts = -1\n", "generator.posts"),
    ("[generator]\nposts = 2\nspikes = 3\n", "generator.spikes"),
    ("[generator]\ncrate_min = 0.5\ncrate_max = 0.2\n", "generator.crate_min"),
    ("[generator]\nmin_gap = 0.4\ncorridor_width = 0.3\n", "generator.corridor_width"),
    ("[generator]\nseed_start = 999990\nmaps = 20\n", "generator.maps"),
])  # fmt: skip
def test_bad_generator_tables_name_the_key(text, key):
    base = 'name = "g"\n[arena]\nwidth = 3.0\nlength = 3.0\n[[robots]]\nname = "robot_0"\n'
    with pytest.raises(ScenarioError) as err:
        parse_scenario(base + text, "g.toml")
    assert key in str(err.value) and "g.toml" in str(err.value)


def test_render_map_draws_the_maps(tmp_path):
    from marl_robobo.cli import main

    out = tmp_path / "maps.png"
    result = CliRunner().invoke(main, ["render-map", "gen_clutter", "--maps", "4", "--held-out", "--size", "120", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 2000 and f"seeds {HELD_OUT_START}..{HELD_OUT_START + 3}" in result.output
    result = CliRunner().invoke(main, ["render-map", "oa_walls", "--out", str(out)])
    assert result.exit_code == 2 and "has no [generator] table" in result.output


def test_a_map_loads_by_name_and_seed_and_a_protocol_evaluates_held_out_maps():
    assert load_scenario("gen_clutter#1000003") == fixed_map(load_scenario("gen_clutter"), 1_000_003)
    with pytest.raises(KeyError, match="has no \\[generator\\] table"):
        load_scenario("oa_walls#3")
    with pytest.raises(KeyError, match="a map seed after the '#'"):
        load_scenario("gen_clutter#x")
    from marl_robobo.experiments.protocols import load_protocol

    maps = load_protocol("obstacle_avoidance_general").evaluation.maps()
    assert maps[:2] == ["gen_clutter#1000000", "gen_clutter#1000001"] and len(maps) == 20 + 4 and "oa_rooms" in maps
