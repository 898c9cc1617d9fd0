"""The ``marl-robobo`` command."""

from __future__ import annotations

from pathlib import Path

import click
from tqdm import tqdm

from marl_robobo.controllers import WANDERER_LEVELS, Wanderer
from marl_robobo.sim import World, builtin_scenarios, load_scenario
from marl_robobo.sim.render import compose, save_video


@click.group()
def main() -> None:
    """Learn Robobo behaviours in simulation and carry them to real robots."""


@main.command()
def scenarios() -> None:
    """List the built-in scenarios."""
    for name in builtin_scenarios():
        click.echo(f"{name:<16} {load_scenario(name).description}")


@main.command()
@click.argument("scenario", default="predator_prey")
@click.option("--steps", default=150, show_default=True, help="Control steps to simulate.")
@click.option("--seed", default=0, show_default=True)
@click.option("--level", type=click.IntRange(1, 5), default=4, show_default=True, help="Wanderer difficulty level.")
@click.option("--size", default=360, show_default=True, help="Pixels along the arena's longer side.")
@click.option("--fps", default=10.0, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("results/rollout.gif"), show_default=True)
def rollout(scenario: str, steps: int, seed: int, level: int, size: int, fps: float, out: Path) -> None:
    """Drive every robot of SCENARIO with the scripted wanderer and save a GIF or MP4.

    SCENARIO is a built-in name (see `marl-robobo scenarios`) or the path of a .toml file.
    The video shows the top-down view with each robot's camera frame beside it.
    """
    world = World(_load(scenario), seed=seed)
    world.reset()
    drivers = [Wanderer.level(level) for _ in world.robots]
    frames = [compose(world, size)]
    for _ in tqdm(range(steps), desc=f"rollout {world.scenario.name}", unit="step"):
        readings = world.ir().readings
        for i, driver in enumerate(drivers):
            world.set_wheels(i, *driver.act(readings[i], world.rng))
        world.step()
        frames.append(compose(world, size))
    path = save_video(frames, out, fps)
    click.echo(f"wrote {path} ({len(frames)} frames; wanderer level {level}: {WANDERER_LEVELS[level]})")


def _load(scenario: str):
    try:
        return load_scenario(scenario)
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise click.BadParameter(str(err).strip("'\""), param_hint="SCENARIO") from None
