"""The ``marl-robobo`` command."""

from __future__ import annotations

import json
import os
from pathlib import Path

import click
from tqdm import tqdm

from marl_robobo.sim import World, builtin_scenarios, load_scenario
from marl_robobo.sim.scenario import ScenarioError, builtin_file, builtin_names, read_toml
from marl_robobo.sim.render import compose, save_video
from marl_robobo.sim.vision import DEFAULT_THRESHOLDS
from marl_robobo.tasks.controllers import WANDERER_LEVELS, Wanderer

TASKS = ["obstacle_avoidance", "foraging", "predator_prey"]
VIDEO_SUFFIXES = (".gif", ".mp4")

# What a user's input can raise, anywhere below a command: each ends in one line, not a traceback.
USER_ERRORS = (ValueError, KeyError, OSError, RuntimeError)


def message_of(err: BaseException) -> str:
    """One line for an exception a user's input caused: a KeyError's own text (not its repr),
    an OSError's file and reason."""
    if isinstance(err, KeyError) and err.args:
        text = str(err.args[0])
    elif isinstance(err, OSError) and err.strerror:
        text = f"{err.filename}: {err.strerror}" if err.filename else err.strerror
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


class _Commands(click.Group):
    """The command group: a user error raised inside a command is shown as ``Error: <one line>``
    with exit status 1 (set MARL_ROBOBO_TRACEBACK=1 to see the traceback instead)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort):
            raise  # click's own ends (a subcommand's --help, Ctrl-C at a prompt) are RuntimeErrors too
        except USER_ERRORS as err:
            if os.environ.get("MARL_ROBOBO_TRACEBACK"):
                raise
            raise click.ClickException(message_of(err)) from None


@click.group(cls=_Commands)
@click.version_option(package_name="marl_robobo")
def main() -> None:
    """Learn Robobo behaviours in simulation and carry them to real robots."""


def _cluster_options(command):
    """``--backend`` and ``--address``: where a command's jobs run (see
    :mod:`marl_robobo.experiments.engine`)."""
    from marl_robobo.experiments.engine import BACKENDS

    command = click.option("--address", help="Scheduler address for --backend dask (tcp://HOST:8786) or ray (HOST:6379, or auto).")(command)
    return click.option("--backend", type=click.Choice(BACKENDS), default="local", show_default=True,
                        help="Local processes, or a Dask or Ray cluster.")(command)  # fmt: skip


@main.command()
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("results"), show_default=True)
@click.option("--task", "tasks", multiple=True, type=click.Choice(TASKS), help="Tasks to run; repeat for several. Default: all three.")
@click.option("--seeds", type=click.IntRange(1), default=3, show_default=True)
@click.option("--workers", type=click.IntRange(1), help="Processes to train in. Default: one per core.")
@click.option("--epochs", type=click.IntRange(1), help="Cut every stage to this many epochs (a smoke run).")
@click.option("--steps", type=click.IntRange(1), help="Cut every epoch and evaluation episode to this many steps.")
@click.option("--episodes", type=click.IntRange(1), help="Evaluation episodes per scenario and seed.")
def reproduce(out, tasks, seeds, workers, epochs, steps, episodes):
    """Train all three tasks of the paper over several seeds, remake its figures, write a report.

    Writes OUT/report.md (the paper's claims beside this run's, with the learned Q-tables),
    OUT/figures/*.png, OUT/metrics_<task>.csv and OUT/evaluation_<task>.csv (tidy tables),
    OUT/agent_<task>.gif and every run directory under OUT/runs/. Run again into the same OUT
    (after an interruption, say), it resumes the runs and takes the evaluations and transfer
    scores already made from OUT/kept/.
    """
    from marl_robobo.experiments.reproduce import reproduce as run

    report = run(out, tuple(tasks) or tuple(TASKS), seeds, workers, epochs, steps, episodes)
    click.echo(f"wrote {report}")


def _builtin_file(spec: str) -> str:
    """The text of the built-in file ``[KIND:]NAME``: a scenario, protocol or reality profile."""
    kinds = {"scenario": "", "protocol": "protocols", "profile": "reality"}  # and their folders among the built-in files
    kind, _, name = spec.rpartition(":")
    if kind and kind not in kinds:
        raise click.BadParameter(f"expected KIND:NAME with KIND one of {', '.join(kinds)}, got {spec!r}", param_hint="--show")
    found = [k for k, folder in kinds.items() if k == (kind or k) and name in builtin_names(folder)]
    if not found:
        raise click.BadParameter(f"no built-in {kind or 'scenario, protocol or profile'} named {name!r} (`marl-robobo scenarios` lists "
                                 "them)", param_hint="--show")  # fmt: skip
    if len(found) > 1:
        raise click.BadParameter(f"{name!r} is a built-in {' and a '.join(found)}: give " + " or ".join(f"{k}:{name}" for k in found),
                                 param_hint="--show")  # fmt: skip
    return builtin_file(kinds[found[0]], name).read_text()


@main.command()
@click.option("--show", metavar="[KIND:]NAME", help="Print the TOML of a built-in scenario, protocol or reality profile, to start "
              "a file of your own from (KIND: scenario, protocol or profile, for a name that is more than one).")  # fmt: skip
def scenarios(show: str | None) -> None:
    """List the built-in scenarios, training protocols and reality profiles, or print one's file."""
    from marl_robobo.experiments.protocols import builtin_protocols, load_protocol
    from marl_robobo.sim.reality import builtin_profiles, load_reality

    if show:
        click.echo(_builtin_file(show), nl=False)
        return
    click.echo("scenarios:")
    for name in builtin_scenarios():
        click.echo(f"  {name:<28} {load_scenario(name).description}")
    click.echo("protocols (marl-robobo train PROTOCOL):")
    for name in builtin_protocols():
        click.echo(f"  {name:<28} {load_protocol(name).description}")
    click.echo("reality profiles (--profile NAME of transfer, rollout, fake-robobo, deploy and measure-fov; "
               "or a .toml file of your own):")
    for name in builtin_profiles():
        click.echo(f"  {name:<28} {load_reality(name).description}")


@main.command()
@click.argument("scenario", default="predator_prey")
@click.option("--steps", type=click.IntRange(1), default=150, show_default=True, help="Control steps to simulate.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--level", type=click.IntRange(1, 5), default=4, show_default=True, help="Wanderer difficulty level.")
@click.option("--size", type=click.IntRange(64, 4096), default=360, show_default=True, help="Pixels along the arena's longer side.")
@click.option("--fps", type=click.FloatRange(0, 120, min_open=True), default=10.0, show_default=True, help="Frames per second of the video.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("results/rollout.gif"), show_default=True)
@click.option("--profile", default="nominal", show_default=True,
              help="Reality profile the world runs under: a built-in name (`marl-robobo scenarios` lists them) or a .toml file.")
def rollout(scenario: str, steps: int, seed: int, level: int, size: int, fps: float, out: Path, profile: str) -> None:
    """Drive every robot of SCENARIO with the scripted wanderer and save a GIF or MP4.

    SCENARIO is a built-in name (see `marl-robobo scenarios`) or the path of a .toml file.
    The video shows the top-down view with each robot's camera frame beside it; under a
    --profile, the robots drive, sense and see as the profile has them (the frames as the
    phone delivers them: blurred, noisy, late or dropped).
    """
    from marl_robobo.envs.common import ir_states
    from marl_robobo.sim.reality import load_reality

    _check_video(out)
    scenario = _load(scenario)
    try:
        world = World(scenario, seed=seed, reality=load_reality(profile))
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise click.BadParameter(message_of(err), param_hint="--profile") from None
    world.reset()
    drivers = [Wanderer.level(level) for _ in world.robots]
    ir = ir_states(world.scenario, None)  # the wanderer's threshold keeps its distance on either response curve
    frames = [compose(world, size)]
    for _ in tqdm(range(steps), desc=f"rollout {world.scenario.name}", unit="step"):
        readings = world.ir().readings
        for i, driver in enumerate(drivers):
            world.set_wheels(i, *driver.act(ir.calibrated(readings[i]), None, world.rng))
        world.step()
        frames.append(compose(world, size))
    path = save_video(frames, out, fps)
    under = "" if world.reality.is_nominal else f"; under {world.reality.name}"
    click.echo(f"wrote {path} ({len(frames)} frames; wanderer level {level}: {WANDERER_LEVELS[level]}{under})")


@main.command()
@click.argument("protocol")
@click.option("--seed", "seeds", type=click.IntRange(0), multiple=True, help="Seed of a run; repeat for several. Default: --seeds.")
@click.option("--seeds", "n_seeds", type=click.IntRange(1), default=1, show_default=True, help="Seeds 0..N-1, when no --seed is given.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("runs"), show_default=True)
@click.option("--epochs", type=click.IntRange(1), help="Cut every stage to this many epochs.")
@click.option("--steps", type=click.IntRange(1), help="Cut every epoch (and refinement rollout) to this many steps.")
@click.option("--fresh", is_flag=True, help="Start again instead of resuming an interrupted run.")
@click.option("--evaluate/--no-evaluate", default=True, show_default=True, help="Evaluate the greedy policy afterwards.")
@click.option("--workers", type=click.IntRange(1), default=1, show_default=True,
              help="Processes to train the seeds in (or local Dask workers).")  # fmt: skip
@_cluster_options
def train(protocol, seeds, n_seeds, out, epochs, steps, fresh, evaluate, workers, backend, address):
    """Train a Q-table with PROTOCOL (a built-in name or a .toml file), one run per seed.

    Each run goes to OUT/<protocol>__seed<N>/ (config, per-epoch metrics.csv, q_table.json);
    an interrupted run resumes from its last completed epoch. With --evaluate, the greedy
    policy is then run on the protocol's evaluation scenarios, beside the random and
    Braitenberg baselines, into OUT/<protocol>__evaluation.csv.
    """
    from marl_robobo.experiments.engine import run_jobs
    from marl_robobo.experiments.runs import run_dir_name
    from marl_robobo.experiments.training import train as run

    spec = _load_protocol(protocol)
    if epochs or steps:
        spec = spec.scaled(epochs, steps)
    _check_writable(out)
    runs = []
    seeds = list(seeds or range(n_seeds))
    here = workers == 1 and backend == "local"  # one run after another in this process, each with its own progress bar
    jobs = [(spec, seed, out / run_dir_name(spec, seed), not fresh, here) for seed in seeds]
    try:
        outcomes = run_jobs(run, jobs, workers, backend, address, progress=not here, desc="training")
    except ImportError as err:
        raise click.UsageError(message_of(err)) from None
    for (_, seed, run_dir, *_), metrics in zip(jobs, outcomes):
        last = metrics.iloc[-1]
        if "restart" in metrics:
            click.echo(f"{run_dir}: {metrics.restart.nunique()} restarts of {spec.total_epochs} epochs, then refined")
        else:
            click.echo(f"{run_dir}: {len(metrics)} epochs, last cumulative reward {last.cumulative_reward:.1f}")
        runs.append((seed, run_dir))
        if "role" in metrics and metrics.learning.any() and metrics.role.nunique() > 1:
            click.echo(_cotraining_curves(metrics).to_string())
    if evaluate and spec.evaluation.scenarios:
        from marl_robobo.experiments.evaluation import evaluate_runs

        table = evaluate_runs(spec, runs, steps)
        path = out / f"{spec.name}__evaluation.csv"
        table.to_csv(path, index=False)
        click.echo("greedy evaluation, " + _summaries(table, "episodes and seeds"))
        if spec.task == "obstacle_avoidance":
            click.echo(_avoidance_verdict(table))
        click.echo(f"wrote {path}")


def _avoidance_verdict(table) -> str:
    from marl_robobo.experiments.evaluation import avoidance_by_run

    runs = avoidance_by_run(table)
    safe, explores, n = runs["verdict", "safe"], runs["verdict", "explores"], len(runs)
    return (
        "learned table per run (seed):\n" + runs.to_string() + "\n"
        f"{safe.sum()} of {n} runs crash at most 2 times per 1000 steps on every map; "
        f"{(safe & explores).sum()} of {n} also cover at least 1.5 times the random policy's share of every map"
    )


def _by_table(table) -> list[str]:
    """``["table"]`` where an evaluation holds several tables' episodes, to keep them apart."""
    return ["table"] if "table" in table and table["table"].nunique() > 1 else []


def _summary(table):
    """Means over episodes (and seeds) per scenario and policy."""
    by = _by_table(table)
    if "agent" in table:
        columns = ["prey_captured", "steps_to_first_capture", "seen_steps", "seen_close_steps", "longest_seen_run", "cumulative_reward"]
        return table.groupby([*by, "scenario", "policy", "agent"])[columns].mean().round(3)
    columns = ["cumulative_reward", "crashes", "contact_steps", "ir_near_max", "bad_decisions", "coverage"]
    if table["food_collected"].sum():
        columns = ["cumulative_reward", "crashes", "food_collected", "steps_to_all_food", "steps_per_food"]
    return table.groupby([*by, "scenario", "policy"])[columns].mean().round(3)


def _team_summary(table):
    """A chase's predators as a team, per scenario and policy: the share of the prey caught, of
    the episodes that catch every prey, and the median steps until the last is caught (an
    episode that leaves one free counts its length), as ``transfer`` and ``crossplay`` score."""
    from marl_robobo.experiments.measures import chase_outcomes

    by = _by_table(table)
    episode = [k for k in ("table", "run") if k in table] + ["scenario", "policy", "episode"]
    episodes = chase_outcomes(table, episode)
    episodes = episodes.assign(every_prey=episodes.time_to_capture.notna().astype(float),
                               time_to_capture=episodes.time_to_capture.fillna(episodes.steps))  # fmt: skip
    return episodes.groupby([*by, "scenario", "policy"]).agg(
        capture_rate=("captured", "mean"), every_prey_caught=("every_prey", "mean"), time_to_capture=("time_to_capture", "median"),
        episodes=("captured", "size")).round(3)  # fmt: skip


def _summaries(table, over: str = "episodes") -> str:
    """The means over episodes (``over`` says what else they pool), and for a chase its
    predators' team scores."""
    text = f"mean over {over}:\n" + _summary(table).to_string()
    if "agent" in table:
        text += ("\nthe predators as a team (capture_rate: the share of the prey caught; time_to_capture: the median steps "
                 "until the last is caught, an episode leaving one free counted whole):\n" + _team_summary(table).to_string())  # fmt: skip
    return text


def _cotraining_curves(metrics):
    """Both sides' curves, one row per epoch: what each side earned, saw and caught."""
    wide = metrics.pivot_table(index="epoch", columns="role", values=["cumulative_reward", "seen_steps"], aggfunc="mean")
    wide.columns = [f"{role}_{name}" for name, role in wide.columns]
    learning = metrics[metrics.learning].groupby("epoch").role.apply(lambda r: "+".join(sorted(set(r))))
    captured = metrics.groupby("epoch").prey_captured.max()
    return wide.assign(learning=learning, prey_captured=captured).round(1)


@main.command()
@click.argument("task", type=click.Choice(TASKS))
@click.option("--table", "table_paths", type=click.Path(exists=True, path_type=Path), multiple=True,
              help="A saved Q-table or a run folder (predator-prey: every agent's table in it; with a baseline --policy, "
              "the run's learning prey's, which the baseline predators chase); repeat for several.")  # fmt: skip
@click.option("--policy", type=click.Choice(["learned", "random", "braitenberg"]), default="learned", show_default=True)
@click.option("--scenario", "scenarios", required=True, multiple=True, help="Scenario name or .toml file, trained on or not; repeat for several.")
@click.option("--protocol", help="Run with this protocol's env options (its [env] table), as its training did: for a baseline, "
              "the settings its learned tables are compared under.")  # fmt: skip
@click.option("--held-out", type=click.IntRange(0), default=0, show_default=True,
              help="Evaluate a procedural --scenario on this many of its held-out maps, map by map (0: maps drawn as in training).")  # fmt: skip
@click.option("--episodes", type=click.IntRange(1), default=5, show_default=True)
@click.option("--steps", type=click.IntRange(1), help="Steps per episode. Default: an epoch of the task (1000; predator-prey 500).")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--env-option", "env_options", multiple=True, help="KEY=VALUE passed to the environment, e.g. ir_threshold=8, "
              "reality=robobo_hardware (a reality profile's name or .toml) to run under a profile, or "
              "reality_ranges='{ ir = { band = [0.0, 15.0] } }' (a TOML inline table) to draw each episode's "
              "profile from ranges.")  # fmt: skip
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), help="Write the metrics table (CSV) here.")
@click.option("--epsilon", type=click.FloatRange(0, 1), default=0.0, show_default=True,
              help="A learned table takes a uniformly random action at this share of the steps instead of its greedy one.")  # fmt: skip
def evaluate(task, table_paths, policy, scenarios, protocol, held_out, episodes, steps, seed, env_options, out, epsilon):
    """Run the greedy policy of saved tables, or a baseline, for some episodes of TASK on each map.

    A learned table runs with the environment options it was trained with; --protocol sets a
    protocol's options first (a table's own then win), and --env-option overrides both. Every
    table meets every map with the same episode seeds. With --epsilon a learned table of a
    single-robot task dithers: its policy is then named learned_eps<EPSILON>. A baseline
    predator-prey --policy with a run's --table chases the run's learning prey, as training's
    own evaluation does.
    """
    import pandas as pd

    from marl_robobo.experiments.evaluation import evaluate as run
    from marl_robobo.experiments.evaluation import evaluate_chase
    from marl_robobo.experiments.measures import check_table_epsilon
    from marl_robobo.learning import QTableMismatch

    if epsilon and policy != "learned":
        raise click.BadParameter(f"only a learned table takes an epsilon; --policy {policy} drives as it is", param_hint="--epsilon")
    try:
        check_table_epsilon(task, epsilon)
    except ValueError as err:
        raise click.BadParameter(message_of(err), param_hint="--epsilon") from None
    if out:
        _check_writable(out.parent)
    steps = steps or (500 if task == "predator_prey" else 1000)
    base = _protocol_env(task, protocol)
    if held_out:
        from marl_robobo.sim.mapgen import with_held_out

        for scenario in scenarios:
            _load(scenario)  # a bad name fails here, naming it
        scenarios = with_held_out(scenarios, held_out)
    frames = []
    try:
        for table_path in table_paths or [None]:
            driver, options = _driver(task, policy, table_path, env_options, base, epsilon)
            for scenario in scenarios:
                if task == "predator_prey":
                    frame = evaluate_chase(driver, _load(scenario), episodes, steps, seed, options, policy)
                else:
                    frame = run(driver, task, _load(scenario), episodes, steps, seed, options)
                frames.append(frame.assign(table=str(table_path) if table_path else policy))
    except (QTableMismatch, KeyError) as err:
        raise click.UsageError(message_of(err)) from None
    table = pd.concat(frames, ignore_index=True)
    click.echo(_summaries(table))
    if out:
        out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(out, index=False)
        click.echo(f"wrote {out}")


@main.command("render-map")
@click.argument("scenario")
@click.option("--maps", type=click.IntRange(1, 64), default=6, show_default=True, help="How many maps to draw.")
@click.option("--held-out", is_flag=True, help="Draw the held-out maps (seeds from 1,000,000), which training never meets.")
@click.option("--first", type=click.IntRange(0), help="The first map seed. Default: the scenario's seed_start (or the held-out start).")
@click.option("--size", type=click.IntRange(64, 1024), default=240, show_default=True, help="Pixels along each map's longer side.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("maps.png"), show_default=True)
def render_map(scenario, maps, held_out, first, size, out):
    """Draw some maps of a procedural SCENARIO (one with a [generator] table) side by side.

    Each map is the one its seed gives, as every reset that draws that seed builds it; the
    label under each names the seed and says whether it keeps the generator's guarantees
    (reachable floor, gaps of at least min_gap).
    """
    import cv2
    import numpy as np

    from marl_robobo.sim import World
    from marl_robobo.sim.mapgen import HELD_OUT_START, fixed_map, map_problems
    from marl_robobo.sim.render import top_down

    template = _load(scenario)
    if template.generator is None:
        raise click.BadParameter(f"{template.name} has no [generator] table: it is one fixed map", param_hint="SCENARIO")
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise click.BadParameter(f"an image file ends in .png or .jpg, got {out.name}", param_hint="--out")
    _check_writable(out.parent)
    start = first if first is not None else HELD_OUT_START if held_out else template.generator.seed_start
    tiles = []
    for seed in range(start, start + maps):
        world = World(fixed_map(template, seed), seed=seed)
        world.reset()
        tile = top_down(world, size, show_ir=False)
        ok = not map_problems(world.scenario, template.generator.min_gap)
        band = np.full((22, tile.shape[1], 3), 250, np.uint8)
        cv2.putText(band, f"map {seed}" + ("" if ok else " (breaks its guarantees)"), (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (20, 20, 20) if ok else (0, 0, 200), 1, cv2.LINE_AA)  # fmt: skip
        tiles.append(np.vstack((tile, band)))
    columns = min(3, len(tiles))
    blank = np.full_like(tiles[0], 255)
    rows = [np.hstack(tiles[i : i + columns] + [blank] * (columns - len(tiles[i : i + columns]))) for i in range(0, len(tiles), columns)]
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.vstack(rows))
    click.echo(f"wrote {out} ({maps} maps of {template.name}, seeds {start}..{start + maps - 1})")


@main.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--episodes", type=click.IntRange(1), default=20, show_default=True, help="Greedy episodes per pairing.")
@click.option("--steps", type=click.IntRange(1), help="Steps per episode. Default: the protocol's evaluation steps.")
@click.option("--seed", type=click.IntRange(0), default=2000, show_default=True, help="Episode seeds, the same in every pairing.")
@click.option("--workers", type=click.IntRange(1), help="Processes to play in (or local Dask workers). Default: one per core.")
@_cluster_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("crossplay"), show_default=True)
def crossplay(runs, episodes, steps, seed, workers, backend, address, out):
    """Play co-training's predators and prey against each other and fixed opponents.

    Every RUN is a finished co-training run (`marl-robobo train predator_prey_cotrain`, or
    `predator_prey_alternating`) with snapshots of both tables, all on one arena (the
    two-against-two runs apart from the others). Each run's predator of every
    snapshot meets its prey of every snapshot; its final predator meets the scripted prey and
    a random one; its final prey meets a random and a Braitenberg predator; and every run's
    final predator meets every other run's final prey. Writes OUT/crossplay.csv (one row per
    episode), OUT/strengths.csv, the heat maps and the arms race as figures, and
    OUT/crossplay.md: which schedule gives the stronger predator and the stronger prey. Each
    pairing's episodes are kept in OUT/pairings/ as soon as it is played: a rerun with the
    same runs and settings plays only the pairings not kept there.
    """
    from marl_robobo.analysis.crossplay import plot_arms_race, plot_fixed_opponents, plot_grids
    from marl_robobo.analysis.plots import save_figure
    from marl_robobo.experiments.crossplay import crossplay as play
    from marl_robobo.experiments.crossplay import strengths, write_report

    _check_writable(out)
    try:
        table = play(list(runs), episodes, steps, seed, workers, keep=out / "pairings", backend=backend, address=address)
    except (FileNotFoundError, ValueError, ImportError) as err:
        raise click.UsageError(message_of(err)) from None
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "crossplay.csv", index=False)
    strengths(table).to_csv(out / "strengths.csv", index=False)
    figures = [save_figure(plot_grids(table), out / "crossplay_grids.png"), save_figure(plot_arms_race(table), out / "arms_race.png"),
               save_figure(plot_fixed_opponents(table), out / "fixed_opponents.png")]  # fmt: skip
    report = write_report(table, out, figures)
    click.echo(report.read_text().split("## Per run", 1)[0].rstrip())
    click.echo(f"wrote {out / 'crossplay.csv'}, {out / 'strengths.csv'}, {report} and {len(figures)} figures")


@main.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--profile", "profiles", multiple=True, help="Reality profile (a built-in name, listed by "
              "`marl-robobo scenarios`, or a .toml file); repeat for several. Default: robobo_hardware and stress.")  # fmt: skip
@click.option("--episodes", type=click.IntRange(1), default=20, show_default=True, help="Episodes per map and profile.")
@click.option("--steps", type=click.IntRange(1), help="Steps per episode. Default: the protocol's evaluation steps.")
@click.option("--seed", type=click.IntRange(0), default=1000, show_default=True)
@click.option("--workers", type=click.IntRange(1), help="Processes to evaluate in (or local Dask workers). Default: one per core.")
@_cluster_options
@click.option("--epsilon", type=click.FloatRange(0, 1),
              help="A single-robot table takes a uniformly random action at this share of the steps. "
              "Default: its protocol's evaluation epsilon (0, greedy, unless the table is polished to dither).")  # fmt: skip
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("transfer"), show_default=True)
def transfer(runs, profiles, episodes, steps, seed, workers, backend, address, epsilon, out):
    """Score finished runs' tables nominally and under reality profiles.

    Every RUN folder (of `marl-robobo train`) is evaluated on its protocol's evaluation maps,
    as its evaluation runs it (greedily, or dithering at its epsilon; see --epsilon),
    nominally and under each profile, with the same episode seeds. Writes
    OUT/transfer.csv (run, scenario, profile, measure, nominal, perturbed, each with its 95 %
    bootstrap interval over the episodes, retained share, epsilon),
    OUT/transfer_correlation.csv (Spearman's rank correlation of nominal and perturbed
    scores across runs) and OUT/transfer.png. Each run's rows are kept in OUT/runs/ as soon
    as it is scored: a rerun with the same settings scores only the runs not kept there.
    """
    from marl_robobo.analysis.plots import save_figure
    from marl_robobo.analysis.transfer import plot_transfer
    from marl_robobo.experiments.transfer import SAFE_CRASHES, rank_correlations, safe_runs, summary
    from marl_robobo.experiments.transfer import transfer as run

    profiles = list(profiles) or ["robobo_hardware", "stress"]
    _check_writable(out)
    try:
        table = run(list(runs), profiles, episodes, steps, seed, workers, epsilon=epsilon, keep=out / "runs", backend=backend,
                    address=address)  # fmt: skip
    except (KeyError, FileNotFoundError, ValueError, ImportError) as err:  # a bad profile names the built-in ones itself
        raise click.UsageError(message_of(err)) from None
    table.to_csv(out / "transfer.csv", index=False)
    correlations = rank_correlations(table)
    correlations.to_csv(out / "transfer_correlation.csv", index=False)
    save_figure(plot_transfer(table), out / "transfer.png")
    click.echo(_summary_text(summary(table)))
    if (table.task == "obstacle_avoidance").any():
        click.echo(f"runs at most {SAFE_CRASHES:g} crashes per 1000 steps on every map:\n" + safe_runs(table).round(3).to_string())
    click.echo(_correlation_text(correlations))
    click.echo(f"wrote {out / 'transfer.csv'}, {out / 'transfer_correlation.csv'}, {out / 'transfer.png'}")


def _summary_text(medians) -> str:
    """What ``transfer`` prints of its medians over runs, and what an infinite share means
    where one is (the CSV keeps it)."""
    text = "median over runs:\n" + medians.to_string()
    if (medians.retained == float("inf")).any():
        text += ("\n(inf: a run's share where it scored 0 under the profile and more nominally, on a measure where lower "
                 "is better, such as crashes; a median is inf where half the runs or more are)")  # fmt: skip
    return text


def _correlation_text(correlations) -> str:
    """What ``transfer`` prints of its rank correlations: the table, and why some or all are
    NaN where they are (the CSV keeps the NaNs)."""
    head = "rank correlation of nominal and perturbed scores across runs"
    if correlations.spearman.isna().all():
        return f"{head}: none (it needs 3 runs of a task with some spread; the most here: {correlations.runs.max()})"
    text = f"{head}:\n" + correlations.round(2).to_string(index=False)
    if correlations.spearman.isna().any():
        text += "\n(NaN: under 3 runs, or one side's scores all equal, as when every table catches every prey)"
    return text


_FOV = click.FloatRange(0, 180, min_open=True, max_open=True)
_TILT = click.FloatRange(-90, 90, min_open=True, max_open=True)


def _frame_size(ctx, param, value: str | None) -> tuple[int, int] | None:
    """``WxH`` (pixels) as (width, height)."""
    if value is None:
        return None
    width, _, height = value.lower().partition("x")
    if not (width.isdigit() and height.isdigit() and int(width) > 0 and int(height) > 0):
        raise click.BadParameter(f"expected WIDTHxHEIGHT in pixels, such as 480x640, got {value!r}")
    return int(width), int(height)


def _check_robot(robot: str, profile: str, **fake_only) -> None:
    """A --robot that names a bad scenario, a fake robot's bad --profile, or a real robot with
    options only a fake one takes (``fake_only``, by option name), is an error before anything
    starts."""
    from marl_robobo.robot.deploy import parse_robot
    from marl_robobo.sim.reality import load_reality

    try:
        _, _, scenario = parse_robot(robot)
        if scenario:
            load_scenario(scenario)
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise click.BadParameter(message_of(err), param_hint="--robot") from None
    if scenario:
        try:
            load_reality(profile)
        except (KeyError, FileNotFoundError, ValueError) as err:
            raise click.BadParameter(message_of(err), param_hint="--profile") from None
    given = [f"--{name.replace('_', '-')}" for name, value in fake_only.items() if value]
    if given and not scenario:
        raise click.BadParameter(f"a real robot sends its own frames: {' and '.join(given)} {'is' if len(given) == 1 else 'are'} "
                                 "for --robot sim:SCENARIO", param_hint=given[0])  # fmt: skip


@main.command("fake-robobo")
@click.option("--scenario", default="oa_obstacles", show_default=True, help="Scenario name or .toml file the robot lives in.")
@click.option("--profile", default="robobo_hardware", show_default=True, help="Reality profile of the simulated robot.")
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", type=click.IntRange(1, 65534), help="Control port (video on the next). Default: from --robot-id.")
@click.option("--robot-id", type=click.IntRange(0), default=0, show_default=True, help="Robot k listens on 40404 + 10 k.")
@click.option("--speed", type=click.FloatRange(0, min_open=True), default=1.0, show_default=True,
              help="Simulated seconds per wall second.")  # fmt: skip
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--drop-after", type=click.FloatRange(0), help="Fault: drop the link after this many seconds.")
@click.option("--stop-irs-after", type=click.FloatRange(0), help="Fault: stop IR statuses after this many seconds.")
@click.option("--stop-frames-after", type=click.FloatRange(0), help="Fault: stop video frames after this many seconds.")
@click.option("--reply-delay", type=click.FloatRange(0), default=0.0, help="Fault: delay every command by this many seconds.")
@click.option("--frame-size", callback=_frame_size, metavar="WxH",
              help="Send frames of this size, as a phone does (a Robobo: 480x640). Default: the scenario camera's.")  # fmt: skip
@click.option("--fov", type=_FOV, help="The frames' horizontal field of view, degrees. Default: the scenario camera's.")
@click.option("--driven", help="The scenario's robot the client drives, by name. Default: its first.")
@click.option("--tables", "tables_run", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="A predator-prey run folder: its tables drive the scenario's other learning robots they are named for.")  # fmt: skip
def fake_robobo(scenario, profile, host, port, robot_id, speed, seed, drop_after, stop_irs_after, stop_frames_after, reply_delay,
                frame_size, fov, driven, tables_run):  # fmt: skip
    """Serve the Robobo remote protocol from a simulated robot, until Ctrl-C.

    robobopy, RoboboSim clients and `marl-robobo deploy` talk to it as to a real Robobo:
    WebSocket control on the port, the JPEG video stream on the next. The client drives the
    scenario's first robot (or --driven); in a predator-prey scenario a scripted prey runs as
    in the environment, a learning robot runs its table from --tables (or stands still), and a
    predator touching a prey is a capture.
    """
    from marl_robobo.learning import QTable, QTableMismatch
    from marl_robobo.robot.fake import FakeRobobo, Faults, check_tables, fake_opponents

    faults = Faults(drop_after, stop_irs_after, stop_frames_after, reply_delay)
    scenario = _load(scenario)
    names = [spec.name for spec in scenario.robots]
    if driven is not None and driven not in names:
        raise click.BadParameter(f"{scenario.name} has no robot {driven!r}; its robots are {', '.join(names)}", param_hint="--driven")
    driven = names.index(driven) if driven is not None else 0
    tables = {}
    if tables_run is not None:
        try:
            run_tables = {p.stem[len("q_table_"):]: QTable.load(p) for p in sorted(tables_run.glob("q_table_*.json"))}
            if not run_tables:
                raise ValueError(f"{tables_run} holds no predator-prey tables (q_table_<agent>.json)")
            tables = fake_opponents(run_tables, scenario, driven)
            if not tables:
                raise ValueError(f"none of {tables_run}'s tables ({', '.join(run_tables)}) is for a learning robot of "
                                 f"{scenario.name} other than the one the client drives")  # fmt: skip
            check_tables(scenario, driven, tables)
        except (QTableMismatch, ValueError) as err:
            raise click.BadParameter(str(err), param_hint="--tables") from None
    try:
        fake = FakeRobobo(scenario, profile, host, port, None if port else robot_id, speed, seed, faults,
                          frame_size=frame_size, fov_deg=fov, driven=driven, tables=tables)  # fmt: skip
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise click.BadParameter(message_of(err), param_hint="--profile") from None
    driving = f", the client driving {names[driven]}" if len(names) > 1 else ""
    driving += "".join(f", {name} running its table from {tables_run}" for name in tables)
    click.echo(f"fake Robobo ({fake.profile.name}) in {fake.world.scenario.name}{driving}: ws://{host}:{fake.port}, video on "
               f"{fake.video_port}; Ctrl-C stops it")  # fmt: skip
    try:
        fake.serve_forever()
    except KeyboardInterrupt:
        captures = f", {len(fake.captured_at)} captures" if fake.world.scenario.is_chase else ""
        click.echo(f"stopped after {fake.steps} physics steps, {fake.crashes} crashes{captures}")
    except OSError as err:
        raise click.ClickException(f"cannot serve on {host}:{fake.port} or {fake.video_port}: {err.strerror}") from None


@main.command()
@click.argument("table_or_run", type=click.Path(exists=True, path_type=Path))
@click.option("--robot", required=True, help="HOST[:ROBOT_ID] of a Robobo, or sim:SCENARIO to start a fake one here.")
@click.option("--steps", type=click.IntRange(1), default=1000, show_default=True, help="Control steps (0.2 s each).")
@click.option("--log", "log_dir", type=click.Path(file_okay=False, path_type=Path), help="Write deploy.csv and summary.json here.")
@click.option("--profile", default="robobo_hardware", show_default=True, help="With sim:SCENARIO, the fake robot's profile.")
@click.option("--speed", type=click.FloatRange(0, min_open=True), default=1.0, show_default=True,
              help="With sim:SCENARIO, the fake robot's simulated seconds per wall second.")  # fmt: skip
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--epsilon", type=click.FloatRange(0, 1),
              help="A learned table takes a uniformly random action at this share of the steps instead of its greedy one. "
              "Default: a run folder's protocol's evaluation epsilon, as transfer scores it (0, greedy, for a table file).")  # fmt: skip
@click.option("--camera-fov", type=_FOV, help="The phone's horizontal field of view, degrees: its frames are cut and scaled "
              "to the simulated camera's view. Default: the simulated camera's.")  # fmt: skip
@click.option("--camera-tilt", type=_TILT, help="How far the phone looks down, degrees (measure-fov --height measures it): "
              "its frames are turned to the simulated camera's view. Default: as the simulated camera looks.")  # fmt: skip
@click.option("--frame-size", callback=_frame_size, metavar="WxH",
              help="With sim:SCENARIO, the fake robot sends frames of this size, as a phone does (a Robobo: 480x640).")  # fmt: skip
@click.option("--agent", help="Which table of a predator-prey run folder to run (predator_0, prey_0, ...). Default: its only one.")
@click.option("--until-capture", is_flag=True, help="With sim:SCENARIO of a chase, end the run where the environment ends the "
              "robot's episode: a prey's at its capture, a predator's once every prey is caught.")  # fmt: skip
@click.option("--overwrite", is_flag=True, help="Replace the deploy log that --log holds already.")
def deploy(table_or_run, robot, steps, log_dir, profile, speed, seed, epsilon, camera_fov, camera_tilt, frame_size, agent,
           until_capture, overwrite):  # fmt: skip
    """Run a saved table's policy on a Robobo, with a live display, a log and its figure.

    TABLE_OR_RUN is a q_table.json or a run folder of `marl-robobo train`: obstacle avoidance,
    foraging, or one robot's side of predator-prey (a predator's table, or a learning prey's:
    the other robots are the world's). With sim:SCENARIO the table drives the robot --agent
    names, or the first of its role; a scripted prey runs its script, and a co-training run
    folder's other tables drive the learning robots they are named for. Only timed moves of
    two control periods are sent, so a robot whose link drops stops by itself; stale data
    stops the wheels and ends the run; Ctrl-C stops the motors before exiting.
    """
    from marl_robobo.learning import QTable, QTableMismatch
    from marl_robobo.robot.controller import TableController
    from marl_robobo.robot.deploy import check_capture, check_log_dir, parse_robot
    from marl_robobo.robot.deploy import deploy as run
    from marl_robobo.robot.real import RobotLinkError
    from marl_robobo.sim.camera import CameraMismatch, TiltMismatch

    try:
        check_log_dir(log_dir, overwrite)
    except FileExistsError as err:
        raise click.BadParameter(f"{err} (--overwrite)", param_hint="--log") from None
    _check_robot(robot, profile, frame_size=frame_size)
    if until_capture:
        scenario = parse_robot(robot)[2]
        try:
            check_capture(load_scenario(scenario) if scenario else None)
        except ValueError as err:
            raise click.BadParameter(str(err), param_hint="--until-capture") from None
    path, agent, others = _deploy_table(table_or_run, agent)
    try:
        table = QTable.load(path)
        opponents = {name: QTable.load(other) for name, other in others.items()}  # a co-training run's other sides
    except (FileNotFoundError, QTableMismatch) as err:
        raise click.BadParameter(str(err), param_hint="TABLE_OR_RUN") from None
    if epsilon is None:
        epsilon = _evaluation_epsilon(table_or_run)
        if epsilon:
            click.echo(f"note: dithering at --epsilon {epsilon:g}, as this run's protocol evaluates its table (--epsilon 0: greedy)")
    try:
        seer = TableController(table)
    except (QTableMismatch, ValueError) as err:
        raise click.BadParameter(str(err), param_hint="TABLE_OR_RUN") from None
    if seer.needs_camera and camera_tilt is None and seer.camera.tilt_deg:
        click.echo(f"note: the table's camera looks {seer.camera.tilt_deg:g} degrees down; tilt the phone as much, "
                   "or give its tilt with --camera-tilt (measure-fov --height measures it)")  # fmt: skip
    with tqdm(total=steps, desc="deploy", unit="step") as bar:

        def display(deployment, row):
            bar.set_postfix_str(f"{row['state']} -> {row['action']} ({row['left']}, {row['right']}); "
                                f"IR {row['ir_age']:.2f} s, link {row['link_age']:.2f} s old")  # fmt: skip
            bar.update()

        try:
            summary = run(table, robot, steps, log_dir, profile, speed, seed, display, epsilon=epsilon, camera_fov=camera_fov,
                          frame_size=frame_size, camera_tilt=camera_tilt, agent=agent, opponents=opponents,
                          until_capture=until_capture, overwrite=overwrite)  # fmt: skip
        except CameraMismatch as err:
            raise click.BadParameter(str(err), param_hint="--camera-tilt" if isinstance(err, TiltMismatch) else "--camera-fov") from None
        except (QTableMismatch, ValueError) as err:
            raise click.BadParameter(str(err), param_hint="TABLE_OR_RUN") from None
        except (KeyError, FileNotFoundError) as err:
            raise click.BadParameter(message_of(err), param_hint="--profile") from None
        except RobotLinkError as err:
            raise click.ClickException(str(err)) from None
    click.echo("\n".join(f"{k}: {v}" for k, v in summary.items()))
    if log_dir:
        click.echo(f"wrote {log_dir / 'deploy.csv'}, summary.json and the figure deploy.png")
    code = {"finished": 0, "interrupted": 130, "stopped": 1}[summary["outcome"]]
    if code:
        raise SystemExit(code)


@main.command("measure-fov")
@click.option("--robot", required=True, help="HOST[:ROBOT_ID] of a Robobo, or sim:SCENARIO to start a fake one here.")
@click.option("--width", "card_width", type=click.FloatRange(0, min_open=True), required=True, help="The card's width, m.")
@click.option("--distance", type=click.FloatRange(0, min_open=True), required=True,
              help="From the phone's lens to the card's centre, straight, m.")  # fmt: skip
@click.option("--colour", type=click.Choice(list(DEFAULT_THRESHOLDS)), default="green", show_default=True,
              help="The card's colour (the blob detector's).")  # fmt: skip
@click.option("--frames", type=click.IntRange(1), default=10, show_default=True, help="Frames to measure on.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("camera_fov"), show_default=True,
              help="Write fov.json and fov.png (the last frame, with what was measured) here.")  # fmt: skip
@click.option("--profile", default="robobo_hardware", show_default=True, help="With sim:SCENARIO, the fake robot's profile.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--frame-size", callback=_frame_size, metavar="WxH",
              help="With sim:SCENARIO, the fake robot sends frames of this size, as a phone does (a Robobo: 480x640).")  # fmt: skip
@click.option("--height", "rise", type=float,
              help="The card's centre above the lens, m (negative: below): the phone's tilt is measured too.")  # fmt: skip
@click.option("--fov", type=_FOV, help="With sim:SCENARIO, the fake robot's frames' horizontal field of view, degrees.")
def measure_fov(robot, card_width, distance, colour, frames, out, profile, seed, frame_size, rise, fov):
    """Measure the horizontal field of view of a Robobo's phone, for `deploy --camera-fov`,
    and with --height its tilt, for `deploy --camera-tilt`.

    Stand a flat card of a plain colour square to the robot, its centre near the middle of
    the phone's frame, in front of a plain background; give its width and the straight
    distance from the lens to its centre. The robot does not move. The field of view comes
    from the card's width in pixels on its centre line (pinhole camera), as the median over
    the frames; the tilt from where the card's centre shows. `--robot sim:camera_target
    --frame-size 480x640 --fov 80 --colour blue --width 0.1 --distance 0.35 --height 0`
    measures a fake robot's.
    """
    from marl_robobo.robot.calibrate import TargetNotMeasurable, measure_robot_fov, where
    from marl_robobo.robot.real import RobotLinkError

    _check_robot(robot, profile, frame_size=frame_size, fov=fov)
    try:
        measured = measure_robot_fov(robot, card_width, distance, colour, frames, out, profile, seed, frame_size, fov, rise)
    except TargetNotMeasurable as err:
        raise click.ClickException(f"{err} (what the phone saw: {out / 'fov.png'})") from None
    except ValueError as err:
        raise click.BadParameter(str(err), param_hint="--width/--distance/--height") from None
    except RobotLinkError as err:
        raise click.ClickException(str(err)) from None
    click.echo(f"horizontal field of view: {measured.fov_deg:.1f} degrees ({measured.frames} frames of "
               f"{measured.frame_size[0]} x {measured.frame_size[1]}: {measured.low_deg:.1f} to {measured.high_deg:.1f}); "
               f"the card {measured.width_px:.1f} px wide, its centre {where(*measured.offset)}")  # fmt: skip
    deploy_with = f"--camera-fov {measured.fov_deg:.1f}"
    if measured.tilt_deg is not None:
        sign, way = (1, "down") if measured.tilt_deg >= 0 else (-1, "up")
        low, high = sorted(sign * t for t in (measured.tilt_low_deg, measured.tilt_high_deg))
        click.echo(f"the phone looks {sign * measured.tilt_deg:.1f} degrees {way} (single frames {low:.1f} to {high:.1f})")
        deploy_with += f" --camera-tilt {measured.tilt_deg:.1f}"
    click.echo(f"deploy with {deploy_with}")
    click.echo(f"wrote {out / 'fov.json'}, {out / 'fov.png'}")


@main.command()
@click.argument("protocol")
@click.option("--set", "sets", multiple=True, required=True, metavar="KEY=V1,V2",
              help="A protocol field or env option and its values, e.g. alpha=0.05,0.1 or env.ir_threshold=8,12; repeat.")  # fmt: skip
@click.option("--seeds", "seed_text", default="0-4", show_default=True, help="Seeds to cross every setting with: 0-19, 0,3,5.")
@click.option("--random", type=click.IntRange(1), help="Run this many settings drawn from the grid instead of all of it.")
@click.option("--epochs", type=click.IntRange(1), help="Cut every stage to this many epochs.")
@click.option("--steps", type=click.IntRange(1), help="Cut every epoch, rollout and evaluation episode to this many steps.")
@click.option("--evaluate", "scenarios", multiple=True, help="Evaluation map; repeat. Default: the protocol's.")
@click.option("--episodes", type=click.IntRange(1), help="Evaluation episodes per map. Default: the protocol's.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), help="Default: sweeps/<protocol>.")
@click.option("--workers", type=click.IntRange(1), help="Local processes, or local Dask workers. Default: one per core.")
@_cluster_options
def sweep(protocol, sets, seed_text, random, epochs, steps, scenarios, episodes, out, workers, backend, address):
    """Sweep settings of PROTOCOL crossed with seeds: every run an ordinary, resumable run folder.

    Writes OUT/runs/<protocol>__<setting>__seed<N>/, OUT/sweep.csv (one row per run: the
    settings, the seed, the task's evaluation measures; a failed run with its error) and
    OUT/sweep.png (each measure against each setting, 95 % intervals over runs). Running the
    same sweep again skips what is finished.
    """
    from marl_robobo.analysis.plots import save_figure
    from marl_robobo.analysis.sweep import plot_sweep
    from marl_robobo.experiments.sweep import measures_of, parse_seeds, parse_values, resolve_key, summary
    from marl_robobo.experiments.sweep import sweep as run

    spec = _load_protocol(protocol)
    axes = {}
    for text in sets:
        key, sep, values = text.partition("=")
        try:
            if not sep:
                raise ValueError(f"expected KEY=V1,V2,..., got {text!r}")
            axes[resolve_key(spec, key.strip())] = parse_values(values)
        except (KeyError, ValueError) as err:
            raise click.BadParameter(message_of(err), param_hint="--set") from None
    try:
        seeds = parse_seeds(seed_text)
    except ValueError as err:
        raise click.BadParameter(str(err), param_hint="--seeds") from None
    out = out or Path("sweeps") / spec.name
    _check_writable(out)
    try:
        for scenario in scenarios:  # before any run starts
            load_scenario(scenario)
        table = run(spec, axes, seeds, out, random, epochs, steps, list(scenarios) or None, episodes, workers, backend, address)
    except (KeyError, ValueError, ImportError) as err:
        raise click.UsageError(message_of(err)) from None
    measures = measures_of(table)
    if measures:
        save_figure(plot_sweep(table, list(axes), measures), out / "sweep.png")
        click.echo("mean over seeds (95 % interval half-width):\n" + summary(table, list(axes), measures).to_string())
    failed = table[table.status != "ok"]
    for _, row in failed.iterrows():
        click.echo(f"failed: seed {row.seed}, " + ", ".join(f"{k}={row[k]}" for k in axes) + f": {row.error}")
    click.echo(f"{len(table) - len(failed)} of {len(table)} runs finished; wrote {out / 'sweep.csv'}"
               + (f" and {out / 'sweep.png'}" if measures else ""))  # fmt: skip


def _check_video(path: Path) -> None:
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise click.BadParameter(f"a video file ends in {' or '.join(VIDEO_SUFFIXES)}, got {str(path)!r}", param_hint="--out")
    _check_writable(path.parent)


def _check_writable(folder: Path) -> None:
    """Fail now, not after the work, if ``folder`` cannot be made or written; makes nothing."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise click.BadParameter(f"{folder} is a file; a folder is needed here", param_hint="--out")
    existing = next((p for p in (folder, *folder.parents) if p.exists()), Path.cwd())
    if not existing.is_dir():
        raise click.BadParameter(f"cannot write to {folder}: {existing} is a file", param_hint="--out")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise click.BadParameter(f"cannot write to {folder}: {existing} is not writable", param_hint="--out")


@main.command()
@click.argument("task", type=click.Choice(TASKS))
@click.option("--table", "table_path", type=click.Path(exists=True, path_type=Path),
              help="A q_table.json of `train`, or a run folder (predator-prey: every q_table_<agent>.json in it).")  # fmt: skip
@click.option("--policy", type=click.Choice(["learned", "random", "braitenberg"]), default="learned", show_default=True)
@click.option("--scenario", required=True)
@click.option("--steps", type=click.IntRange(1), default=200, show_default=True)
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True)
@click.option("--protocol", help="Run with this protocol's env options (its [env] table); a table's own then win.")
@click.option("--env-option", "env_options", multiple=True, help="KEY=VALUE passed to the environment.")
@click.option("--size", type=click.IntRange(64, 4096), default=360, show_default=True, help="Pixels along the arena's longer side.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("results/agent.gif"), show_default=True)
def render(task, table_path, policy, scenario, steps, seed, protocol, env_options, size, out):
    """Save a GIF (or MP4) of a policy driving TASK: top-down view and camera frame.

    A learned table runs with the environment options it was trained with (its protocol's
    [env] table, saved in the table); --env-option overrides them.
    """
    _check_video(out)
    driver, options = _driver(task, policy, table_path, env_options, _protocol_env(task, protocol))
    if task == "predator_prey":
        from marl_robobo.experiments.rendering import render_chase

        tables = list(driver.values())
        frames = render_chase(driver, _load(scenario), steps, seed, size, options, progress=True, policy=policy,
                              label=_driven_by(policy, tables))  # fmt: skip
    else:
        from marl_robobo.experiments.rendering import render_episode

        tables = [driver.table] if policy == "learned" else []
        frames = render_episode(driver, task, _load(scenario), steps, seed, size, options, progress=True,
                                label=_driven_by(policy, tables))  # fmt: skip
    click.echo(f"wrote {save_video(frames, out, 5)} ({len(frames)} frames)")


def _driven_by(policy: str, tables: list) -> str:
    """A video's caption of what drives it: the tables' protocol and seed, or the baseline."""
    if policy != "learned" or not tables:
        return f"{policy} policy"
    meta = tables[0].metadata
    return f"{meta.get('protocol', 'a table')}, seed {meta.get('seed', '?')}"


def _deploy_table(table_or_run: Path, agent: str | None) -> tuple[Path, str | None, dict[str, Path]]:
    """The table file deploy runs (TABLE_OR_RUN itself, a run folder's single-robot table, or
    one of a predator-prey run folder's: ``agent``'s, or its only one), the agent it is for
    (None but in a predator-prey run folder), and that folder's other tables by agent."""
    if not table_or_run.is_dir():
        if agent is not None:
            raise click.BadParameter("picks a table of a predator-prey run folder; TABLE_OR_RUN is a table file", param_hint="--agent")
        return table_or_run, None, {}
    tables = {p.stem[len("q_table_"):]: p for p in sorted(table_or_run.glob("q_table_*.json"))}
    if not tables:
        if agent is not None:
            raise click.BadParameter("picks a table of a predator-prey run folder; this run has one table", param_hint="--agent")
        return table_or_run / "q_table.json", None, {}
    if agent is None and len(tables) > 1:
        raise click.BadParameter(f"this predator-prey run has a table for each of {', '.join(tables)}: pick one", param_hint="--agent")
    agent = next(iter(tables)) if agent is None else agent
    if agent not in tables:
        raise click.BadParameter(f"this run has no table for {agent!r}; it has {', '.join(tables)}", param_hint="--agent")
    return tables.pop(agent), agent, tables


def _evaluation_epsilon(table_or_run: Path) -> float:
    """The evaluation epsilon of a run folder's protocol (0 for a table file, or none given)."""
    from marl_robobo.experiments.runs import RunDirectory
    from marl_robobo.experiments.transfer import evaluation_epsilon

    config = RunDirectory(table_or_run).config
    return evaluation_epsilon(json.loads(config.read_text())["protocol"]) if config.is_file() else 0.0


def _driver(task: str, policy: str, table_path: Path | None, env_options, base: dict | None = None, epsilon: float = 0.0) -> tuple:
    """What drives the robots, and the env options to run it with (``base``, a protocol's,
    then a learned table's own, then --env-option): predator-prey tables by agent (none for a
    baseline), or a single-robot policy."""
    if task == "predator_prey":
        tables = _chase_tables(table_path) if policy == "learned" or table_path is not None else {}
        if policy != "learned" and table_path is not None:  # the baseline predators chase the run's learning prey
            tables = {agent: table for agent, table in tables.items() if agent.startswith("prey")}
            if not tables:
                raise click.UsageError(f"--policy {policy} with --table drives the run's learning prey by its table, "
                                       f"and {table_path} holds no prey's table (q_table_prey_<n>.json)")  # fmt: skip
        return tables, {**(base or {}), **_trained_env(task, tables.values(), env_options)}
    if table_path is not None and policy != "learned":
        raise click.UsageError(f"--table is for --policy learned; --policy {policy} drives without a table")
    chosen = _policy(policy, table_path, epsilon)
    return chosen, {**(base or {}), **_trained_env(task, [chosen.table] if policy == "learned" else [], env_options)}


def _protocol_env(task: str, name: str | None) -> dict:
    """The env options of a protocol of ``task`` (``{}`` without one)."""
    if name is None:
        return {}
    from marl_robobo.experiments.protocols import load_protocol

    try:
        protocol = load_protocol(name)
    except (ValueError, KeyError, OSError) as err:
        raise click.BadParameter(message_of(err), param_hint="--protocol") from None
    if protocol.task != task:
        raise click.BadParameter(f"{name} is a protocol of {protocol.task}, not {task}", param_hint="--protocol")
    return dict(protocol.env)


def _chase_tables(path: Path | None) -> dict:
    """Predator-prey tables by agent: every q_table_<agent>.json of a run directory, or one file."""
    from marl_robobo.experiments.runs import load_tables
    from marl_robobo.learning import QTable

    if path is None:
        raise click.UsageError("--policy learned needs --table: a run directory of `train predator_prey`, or a table")
    if not path.is_dir():  # one table: a predator's
        return {"predator_0": QTable.load(path)}
    tables = load_tables(path)
    if not tables:
        raise click.UsageError(f"no q_table_<agent>.json in {path}")
    return tables


def _policy(name: str, table_path: Path | None, epsilon: float = 0.0):
    from marl_robobo.experiments.policies import BraitenbergPolicy, RandomPolicy, TablePolicy
    from marl_robobo.learning import QTable

    if name == "learned":
        if table_path is None:
            raise click.UsageError("--policy learned needs --table PATH (a q_table.json written by `train`)")
        if table_path.is_dir() and (table_path / "q_table.json").is_file():  # a run folder
            table_path = table_path / "q_table.json"
        return TablePolicy(QTable.load(table_path), epsilon)
    return RandomPolicy() if name == "random" else BraitenbergPolicy()


def _trained_env(task: str, tables, pairs) -> dict:
    """The env options the tables were trained with, then the --env-option pairs on top, checked
    against the task's environment."""
    from marl_robobo.envs.options import check_env_options

    options = {}
    for table in tables:
        options.update(table.metadata.get("env", {}))
    try:
        given = check_env_options(task, _env_options(pairs), "--env-option", key="")
    except ValueError as err:
        raise click.BadParameter(message_of(err).removeprefix("--env-option: "), param_hint="--env-option") from None
    return {**options, **given}


def _env_options(pairs) -> dict:
    options = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise click.BadParameter(f"expected KEY=VALUE, got {pair!r}", param_hint="--env-option")
        if value.lstrip()[:1] in ("{", "["):  # an inline table or array, as a protocol's TOML writes it
            try:
                options[key] = read_toml(f"value = {value}", "--env-option")["value"]
            except ScenarioError:
                raise click.BadParameter(f"{key}: expected a TOML inline table or array, such as {{ ir = {{ band = [0.0, 15.0] }} }}, "
                                         f"got {value!r}", param_hint="--env-option") from None  # fmt: skip
            continue
        try:
            options[key] = float(value)
        except ValueError:
            options[key] = {"true": True, "false": False}.get(value.lower(), value)
    return options


def _load_protocol(protocol: str):
    from marl_robobo.experiments.protocols import load_protocol

    try:
        return load_protocol(protocol)
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise click.BadParameter(message_of(err), param_hint="PROTOCOL") from None


def _load(scenario: str):
    try:
        return load_scenario(scenario)
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise click.BadParameter(message_of(err), param_hint="SCENARIO") from None
