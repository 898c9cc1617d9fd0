"""``marl-robobo reproduce``: the paper's three tasks over several seeds, its figures and a report.

Runs every protocol of the chosen tasks for every seed, in parallel over the local cores
(:mod:`~marl_robobo.experiments.engine`);
evaluates the greedy policies beside the baselines; redraws the paper's figures as learning
curves averaged over seeds; saves a GIF of each trained agent; writes ``report.md``, the
paper's claims beside what this run measured, with the learned greedy Q-tables. Its transfer
section sets each task's best nominal-trained tables beside domain-randomized ones, scored
nominally and under the ``robobo_hardware`` and ``stress`` reality profiles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from marl_robobo.analysis.plots import FIGURES, plot_baselines, plot_figure, save_figure
from marl_robobo.analysis.transfer import plot_transfer
from marl_robobo.experiments.engine import run_jobs
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.runs import run_dir_name
from marl_robobo.experiments.training import train
from marl_robobo.experiments.transfer import summary as summary_of_transfer
from marl_robobo.experiments.transfer import transfer_run
from marl_robobo.learning import QTable

#: The paper's protocol of each task first, then the variants drawn beside it.
PROTOCOLS: dict[str, tuple[str, ...]] = {
    "obstacle_avoidance": ("obstacle_avoidance", "obstacle_avoidance_explore", "obstacle_avoidance_refined"),
    "foraging": ("foraging", "foraging_eat", "foraging_refined"),
    "predator_prey": ("predator_prey", "predator_prey_capture", "predator_prey_cotrain"),
}
#: The variant that learns each task best, whose trained agent the GIFs show.
SHOWN: dict[str, str] = {
    "obstacle_avoidance": "obstacle_avoidance_refined", "foraging": "foraging_refined", "predator_prey": "predator_prey_capture",
}

#: Each task's domain-randomized protocol, whose tables the transfer section sets beside SHOWN's.
RANDOMIZED: dict[str, str] = {
    "obstacle_avoidance": "obstacle_avoidance_dr", "foraging": "foraging_dr", "predator_prey": "predator_prey_dr",
}
#: The reality profiles the transfer section scores every table under.
TRANSFER_PROFILES = ("robobo_hardware", "stress")

#: What the paper reports, per task (see the reference notes on the tasks).
PAPER_CLAIMS: dict[str, str] = {
    "obstacle_avoidance": (
        "Cumulative reward falls in the first epochs, then rises. Crashes were very low on map (i), rose on "
        "map (ii) and fell on map (iii); bad decisions fell slightly on map (i) and stayed level on the others. "
        "The authors call the result below expectations."
    ),
    "foraging": (
        "Cumulative reward rises linearly; after learning all food is collected (the paper stopped at 6 of 7, "
        "its placement put food outside the arena), in a little over half of the 1000 steps; steps per food fall."
    ),
    "predator_prey": (
        "Cumulative reward falls in the first half and rises in the last five epochs; the steps the prey is "
        "seen, seen close, and seen consecutively all grow over the epochs; the predator learns to follow the prey."
    ),
}


def _train_job(protocol_name: str, seed: int, out: str, epochs: int | None, steps: int | None) -> tuple[str, int, str]:
    protocol = load_protocol(protocol_name)
    if epochs or steps:
        protocol = protocol.scaled(epochs, steps)
    run_dir = Path(out) / "runs" / run_dir_name(protocol, seed)
    train(protocol, seed, run_dir, progress=False)
    return protocol_name, seed, str(run_dir)


def _evaluate_job(protocol_name: str, runs: list, steps: int | None, episodes: int | None) -> pd.DataFrame:
    import dataclasses

    from marl_robobo.experiments.evaluation import evaluate_runs

    protocol = load_protocol(protocol_name)
    if episodes:
        protocol = dataclasses.replace(protocol, evaluation=dataclasses.replace(protocol.evaluation, episodes=episodes))
    return evaluate_runs(protocol, runs, steps, progress=False)


def reproduce(
    out: str | Path = "results",
    tasks: tuple[str, ...] = tuple(PROTOCOLS),
    seeds: int = 3,
    workers: int | None = None,
    epochs: int | None = None,
    steps: int | None = None,
    episodes: int | None = None,
    gif_steps: int = 120,
    progress: bool = True,
) -> Path:
    """Train, evaluate, plot and report into ``out``; returns the path of ``report.md``.

    ``epochs``, ``steps`` and ``episodes`` cut the protocols down (a smoke run); left out,
    every protocol runs as written.
    """
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    jobs = [(p, s, str(out), epochs, steps) for task in tasks for p in (*PROTOCOLS[task], RANDOMIZED[task]) for s in range(seeds)]
    runs: dict[str, list[tuple[int, str]]] = {}
    for name, seed, run_dir in run_jobs(_train_job, jobs, workers, progress=progress, desc="training"):
        runs.setdefault(name, []).append((seed, run_dir))
    evaluated = [p for task in tasks for p in PROTOCOLS[task]]
    jobs = [(name, runs[name], steps, episodes) for name in evaluated]
    evaluations = dict(zip(evaluated, run_jobs(_evaluate_job, jobs, workers, progress=progress, desc="evaluating")))
    jobs = [(d, list(TRANSFER_PROFILES), episodes or 3, steps) for task in tasks for p in (SHOWN[task], RANDOMIZED[task]) for _, d in runs[p]]
    transfers = pd.concat(run_jobs(transfer_run, jobs, workers, progress=progress, desc="transfer"))
    transfers.to_csv(out / "transfer.csv", index=False)

    metrics = {}
    for task in tasks:
        metrics[task] = pd.concat([pd.read_csv(Path(d) / "metrics.csv") for p in PROTOCOLS[task] for _, d in runs[p]])
        metrics[task].to_csv(out / f"metrics_{task}.csv", index=False)
        pd.concat([evaluations[p] for p in PROTOCOLS[task]]).to_csv(out / f"evaluation_{task}.csv", index=False)

    figures = _draw_figures(out / "figures", metrics, evaluations, tasks, progress)
    for task in tasks:
        figures[task].append(save_figure(plot_transfer(transfers[transfers.task == task]), out / "figures" / f"transfer_{task}.png"))
    gifs = _render_agents(out, runs, tasks, gif_steps)
    return _write_report(out, tasks, metrics, evaluations, runs, figures, gifs, transfers)


def _save(fig, path: Path, drawn: list[Path]) -> None:
    drawn.append(save_figure(fig, path))


def _draw_figures(folder: Path, metrics, evaluations, tasks, progress) -> dict[str, list[Path]]:
    drawn: dict[str, list[Path]] = {t: [] for t in tasks}
    for figure in tqdm(FIGURES, desc="figures", unit="figure", disable=not progress):
        task = figure.protocol
        if task not in tasks:
            continue
        table = metrics[task]
        protocols = PROTOCOLS[task]
        own = table[table.protocol == protocols[0]]
        compare = {p: table[table.protocol == p] for p in protocols[1:]}
        if figure.by_stage:  # one curve per map already; the variant gets its own figure
            for protocol in protocols:
                fig = plot_figure(figure, table[table.protocol == protocol])
                fig.axes[0].set_title(f"{figure.title}\n{protocol}")
                _save(fig, folder / f"{figure.name}_{protocol}.png", drawn[task])
            continue
        _save(plot_figure(figure, own, compare), folder / f"{figure.name}.png", drawn[task])
    baselines = {
        "obstacle_avoidance": ("coverage", "share of free cells visited", "Greedy evaluation: coverage"),
        "foraging": ("food_collected", "food items eaten", "Greedy evaluation: food collected"),
        "predator_prey": ("prey_captured", "prey captured per episode", "Greedy evaluation: captures"),
    }
    for task in tasks:
        for protocol in PROTOCOLS[task]:
            ev = evaluations[protocol]
            if task == "predator_prey":
                ev = ev[ev.agent.str.startswith("predator")]
            metric, ylabel, title = baselines[task]
            fig = plot_baselines(ev, metric, ylabel, f"{title} ({protocol})")
            _save(fig, folder / f"baselines_{protocol}.png", drawn[task])
            if task == "obstacle_avoidance":
                fig = plot_baselines(ev, "crashes", "crashes per episode", f"Greedy evaluation: crashes ({protocol})")
                _save(fig, folder / f"baselines_crashes_{protocol}.png", drawn[task])
    return drawn


def _render_agents(out: Path, runs, tasks, steps: int) -> dict[str, Path]:
    """A GIF of each task's trained agent, in the environment its protocol trained it in."""
    from marl_robobo.experiments.policies import TablePolicy
    from marl_robobo.experiments.rendering import render_chase, render_episode
    from marl_robobo.experiments.runs import SINGLE, load_tables
    from marl_robobo.sim.render import save_video

    shown = {"obstacle_avoidance": "oa_maze", "foraging": "foraging", "predator_prey": "predator_prey"}
    gifs = {}
    for task in tasks:
        protocol = load_protocol(SHOWN[task])
        seed, run_dir = runs[protocol.name][0]
        tables = load_tables(run_dir)
        if task == "predator_prey":
            frames = render_chase(tables, shown[task], steps, seed, 240, protocol.env)
        else:
            frames = render_episode(TablePolicy(tables[SINGLE]), task, shown[task], steps, seed, 240, protocol.env)
        gifs[task] = save_video(frames, out / f"agent_{task}.gif", 5)
    return gifs


def _qtable_markdown(table: QTable) -> str:
    header = "| state | " + " | ".join(table.actions) + " | greedy |\n|---|" + "---|" * (len(table.actions) + 1) + "\n"
    rows = []
    for state, values in zip(table.states, table.values):
        best = int(np.argmax(values))
        cells = [f"**{v:.1f}**" if i == best else f"{v:.1f}" for i, v in enumerate(values)]
        rows.append(f"| {state} | " + " | ".join(cells) + f" | {table.actions[best]} |")
    return header + "\n".join(rows) + "\n"


def _measured(task: str, metrics: pd.DataFrame, evaluations: dict) -> list[str]:
    from marl_robobo.experiments.evaluation import avoidance_by_run

    lines = []
    for protocol in PROTOCOLS[task]:
        runs = metrics[metrics.protocol == protocol]
        ev = evaluations[protocol]
        seeds = runs.seed.nunique()
        if task == "obstacle_avoidance":
            summary = ev.groupby(["scenario", "policy"])[["crashes", "coverage"]].mean().unstack("policy")
            summary.columns = [f"{metric}: {policy}" for metric, policy in summary.columns]
            lines.append(f"**{protocol}** ({seeds} seeds). Greedy evaluation, mean crashes per episode and coverage:\n")
            lines.append(summary.round(3).to_markdown() + "\n")
            by_run = avoidance_by_run(ev)
            short = {"crashes per 1000 steps": "crashes ", "coverage / random": "cover ", "verdict": ""}
            by_run.columns = [short[metric] + name for metric, name in by_run.columns]
            lines.append(
                "Per run: `crashes` per 1000 steps, and `cover`: coverage as a multiple of the random policy's; "
                "`safe`: at most 2 crashes per 1000 steps on every map; `explores`: at least 1.5 times "
                "random's coverage on every map.\n"
            )
            lines.append(by_run.to_markdown() + "\n")
        elif task == "foraging":
            done = ev.assign(all_food=ev.steps_to_all_food.notna())  # every item eaten within the episode
            summary = done.groupby("policy").agg(
                food=("food_collected", "mean"), all_food_share=("all_food", "mean"),
                median_steps_to_all_food=("steps_to_all_food", "median"), steps_per_food=("steps_per_food", "median"),
            )  # fmt: skip
            first, last = runs[runs.epoch == runs.epoch.min()], runs[runs.epoch == runs.epoch.max()]
            lines.append(
                f"**{protocol}** ({seeds} seeds). Training: food per epoch {first.food_collected.mean():.1f} in the first "
                f"epoch, {last.food_collected.mean():.1f} in the last. Greedy evaluation:\n"
            )
            lines.append(summary.round(2).to_markdown() + "\n")
        else:
            predators = runs[runs.role == "predator"]
            first, last = predators[predators.epoch == predators.epoch.min()], predators[predators.epoch == predators.epoch.max()]
            ev_pred = ev[ev.agent.str.startswith("predator")]
            captured = ev_pred.groupby("policy").prey_captured.mean()
            lines.append(
                f"**{protocol}** ({seeds} seeds). Training: the predator saw the prey {first.seen_steps.mean():.0f} steps "
                f"in the first epoch and {last.seen_steps.mean():.0f} in the last. Greedy evaluation, prey captured per "
                f"episode: " + ", ".join(f"{k} {v:.2f}" for k, v in captured.items()) + ".\n"
            )
            if runs[runs.role == "prey"].learning.any():  # the prey learns: co-training
                curves = runs.pivot_table(index="epoch", columns="role", values="cumulative_reward", aggfunc="mean").round(1)
                lines.append("Co-training, cumulative reward per epoch of both sides (mean over seeds):\n")
                lines.append(curves.to_markdown() + "\n")
    return lines


def _transfer_section(transfers: pd.DataFrame, tasks) -> list[str]:
    """Medians over seeds of each table's scores under each profile, with the verdict of the
    targets: a randomized table keeps at least 80 % of its nominal performance under
    ``robobo_hardware`` (obstacle avoidance: at most 2 crashes per 1000 steps on every map)."""
    lines = [
        "\n## Sim-to-real transfer\n",
        f"Each table is evaluated greedily, nominally and under the reality profiles {', '.join(TRANSFER_PROFILES)} "
        f"(`scenarios/reality/`), with the same episode seeds ({int(transfers.episodes.iloc[0])} episodes per map); "
        "the randomized protocols train under ranges whose centre neither profile sits at. Medians over seeds; "
        "`retained` is the share of nominal performance kept (for a measure where lower is better, nominal / "
        "perturbed). Full table: `transfer.csv`; Spearman's rank correlation across runs is computed by "
        "`marl-robobo transfer`.\n",
    ]
    for task in tasks:
        table = transfers[transfers.task == task]
        summary = summary_of_transfer(table).reset_index()
        lines.append(f"**{task.replace('_', ' ').capitalize()}** (`{SHOWN[task]}` against `{RANDOMIZED[task]}`, "
                     f"{table.groupby('protocol').run.nunique().min()} seeds each):\n")  # fmt: skip
        lines.append(summary.to_markdown(index=False) + "\n")
        hardware = table[(table.profile == "robobo_hardware") & (table.protocol == RANDOMIZED[task])]
        if task == "obstacle_avoidance":
            crashes = hardware[hardware.measure == "crashes_per_1000_steps"]
            safe = crashes.groupby("run").perturbed.max() <= 2.0
            lines.append(f"Under robobo_hardware, {int(safe.sum())} of {len(safe)} randomized tables crash at most "
                         "2 times per 1000 steps on every map.\n")  # fmt: skip
        else:
            kept = hardware.groupby("measure").retained.median()
            lines.append("Under robobo_hardware, the randomized tables keep a median of "
                         + ", ".join(f"{v:.0%} of `{k}`" for k, v in kept.items()) + " (target: at least 80 %).\n")  # fmt: skip
    return lines


def _write_report(out: Path, tasks, metrics, evaluations, runs, figures, gifs, transfers) -> Path:
    lines = ["# Reproduction report\n", "Made by `marl-robobo reproduce`. Figures are in `figures/`, per-epoch tables in "
             "`metrics_<task>.csv`, greedy evaluations beside the baselines in `evaluation_<task>.csv`.\n"]  # fmt: skip
    for task in tasks:
        lines.append(f"\n## {task.replace('_', ' ').capitalize()}\n")
        lines.append(f"**The paper:** {PAPER_CLAIMS[task]}\n")
        lines.append("**This run:**\n")
        lines.extend(_measured(task, metrics[task], evaluations))
        lines.append("Figures: " + ", ".join(f"[{p.stem}](figures/{p.name})" for p in figures[task]) + "\n")
        lines.append(f"Trained agent: [{gifs[task].name}]({gifs[task].name})\n")
        for protocol in PROTOCOLS[task]:
            seed, run_dir = runs[protocol][0]
            for path in sorted(Path(run_dir).glob("q_table*.json")):
                table = QTable.load(path)
                lines.append(f"Greedy Q-table of `{protocol}`, seed {seed}, `{path.stem}`:\n")
                lines.append(_qtable_markdown(table))
    lines.extend(_transfer_section(transfers, tasks))
    report = out / "report.md"
    report.write_text("\n".join(lines))
    return report
