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

from marl_robobo.analysis.plots import BAND, FIGURES, plot_baselines, plot_distribution, plot_figure, plot_refinement, plot_survival, save_figure
from marl_robobo.analysis.stats import estimates, seeds_phrase
from marl_robobo.analysis.transfer import plot_transfer
from marl_robobo.experiments import claims
from marl_robobo.experiments.engine import run_jobs
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.runs import kept_path, kept_table, run_dir_name, run_digest
from marl_robobo.experiments.training import train
from marl_robobo.experiments.transfer import SAFE_CRASHES, safe_runs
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

#: The map each task's GIF shows.
GIF_SCENARIOS: dict[str, str] = {"obstacle_avoidance": "oa_maze", "foraging": "foraging", "predator_prey": "predator_prey"}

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


def _evaluate_job(protocol_name: str, runs: list, steps: int | None, episodes: int | None, keep: str) -> pd.DataFrame:
    """The evaluation of one protocol's runs, kept in the folder ``keep`` under a name made
    from the runs' configs and tables and the settings (taken from there on a rerun)."""
    import dataclasses

    from marl_robobo.experiments.evaluation import evaluate_runs

    protocol = load_protocol(protocol_name)
    if episodes:
        protocol = dataclasses.replace(protocol, evaluation=dataclasses.replace(protocol.evaluation, episodes=episodes))
    digests = [run_digest(run_dir).hexdigest() for _, run_dir in runs]
    kept = kept_path(keep, f"evaluation-{protocol_name}", digests, [[seed for seed, _ in runs], steps, episodes])
    return kept_table(kept, lambda: evaluate_runs(protocol, runs, steps, progress=False))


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
    keep = out / "kept"  # what evaluation and transfer scored, taken from here on a rerun
    jobs = [(name, runs[name], steps, episodes, str(keep)) for name in evaluated]
    evaluations = dict(zip(evaluated, run_jobs(_evaluate_job, jobs, workers, progress=progress, desc="evaluating")))
    jobs = [(d, list(TRANSFER_PROFILES), episodes or 3, steps, 1000, None, str(keep / "transfer"))
            for task in tasks for p in (SHOWN[task], RANDOMIZED[task]) for _, d in runs[p]]  # fmt: skip
    transfers = pd.concat(run_jobs(transfer_run, jobs, workers, progress=progress, desc="transfer"))
    transfers.to_csv(out / "transfer.csv", index=False)

    metrics = {}
    for task in tasks:
        metrics[task] = pd.concat([pd.read_csv(Path(d) / "metrics.csv") for p in PROTOCOLS[task] for _, d in runs[p]])
        metrics[task].to_csv(out / f"metrics_{task}.csv", index=False)
        pd.concat([evaluations[p] for p in PROTOCOLS[task]]).to_csv(out / f"evaluation_{task}.csv", index=False)

    figures = _draw_figures(out / "figures", metrics, evaluations, tasks, progress, runs)
    for task in tasks:
        figures[task].append(save_figure(plot_transfer(transfers[transfers.task == task]), out / "figures" / f"transfer_{task}.png"))
    gifs = _render_agents(out, runs, tasks, gif_steps)
    return _write_report(out, tasks, metrics, evaluations, runs, figures, gifs, transfers)


def _save(fig, path: Path, drawn: list[Path]) -> None:
    drawn.append(save_figure(fig, path))


def _draw_figures(folder: Path, metrics, evaluations, tasks, progress, runs) -> dict[str, list[Path]]:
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
                fig.axes[0].set_title(f"{figure.title}\n{protocol}; {BAND}", fontsize=9)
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
                fig = plot_baselines(ev, "crashes_per_1000_steps", "contacts per 1000 steps", f"Greedy evaluation: contacts ({protocol})")
                _save(fig, folder / f"baselines_crashes_{protocol}.png", drawn[task])
        _draw_distributions(folder, task, evaluations, drawn[task])
        for protocol in PROTOCOLS[task]:
            refine = [pd.read_csv(Path(d) / "refine.csv").assign(seed=seed) for seed, d in runs[protocol] if (Path(d) / "refine.csv").exists()]
            if refine:
                fig = plot_refinement(pd.concat(refine), f"Refinement of {protocol}")
                _save(fig, folder / f"refinement_{protocol}.png", drawn[task])
    return drawn


def _draw_distributions(folder: Path, task: str, evaluations: dict, drawn: list[Path]) -> None:
    """Per-episode spreads of the greedy evaluation, where a mean would hide them."""
    for protocol in PROTOCOLS[task]:
        ev = evaluations[protocol]
        budget = int(ev.steps.max())
        if task == "obstacle_avoidance":
            fig = plot_distribution(ev.assign(group=ev.policy + "\n" + ev.scenario), "crashes_per_1000_steps",
                                    "contacts per 1000 steps", f"Contacts per episode ({protocol})", by="group")  # fmt: skip
            fig.set_size_inches(10, 3.8)
        elif task == "foraging":
            fig = plot_distribution(ev.assign(to_all=ev.steps_to_all_food.fillna(budget)), "to_all",
                                    f"steps to all food ({budget}: not all eaten)", f"Steps to all food ({protocol})")  # fmt: skip
        else:
            episodes = ev[ev.role == "predator"].groupby(["policy", "run", "episode"], sort=False, as_index=False).steps_to_first_capture.min()
            fig = plot_survival(episodes, "steps_to_first_capture", budget, f"Time to capture, greedy episodes ({protocol})")
        _save(fig, folder / f"distribution_{protocol}.png", drawn)


def _render_agents(out: Path, runs, tasks, steps: int) -> dict[str, Path]:
    """A GIF of each task's trained agent, in the environment its protocol trained it in."""
    from marl_robobo.experiments.policies import TablePolicy
    from marl_robobo.experiments.rendering import render_chase, render_episode
    from marl_robobo.experiments.runs import SINGLE, load_tables
    from marl_robobo.sim.render import save_video

    gifs = {}
    for task in tasks:
        protocol = load_protocol(SHOWN[task])
        seed, run_dir = runs[protocol.name][0]
        tables = load_tables(run_dir)
        label = f"{protocol.name}, seed {seed}"
        if task == "predator_prey":
            frames = render_chase(tables, GIF_SCENARIOS[task], steps, seed, 240, protocol.env, label=label)
        else:
            frames = render_episode(TablePolicy(tables[SINGLE]), task, GIF_SCENARIOS[task], steps, seed, 240, protocol.env, label=label)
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
    interval = "IQM over runs [95 % bootstrap interval], each run's mean over its episodes first"
    for protocol in PROTOCOLS[task]:
        runs = metrics[metrics.protocol == protocol]
        ev = evaluations[protocol]
        seeds = seeds_phrase(runs.seed.nunique())
        shape = f"{ev.episode.nunique()} greedy episodes of up to {int(ev.steps.max())} steps per map and run"
        if task == "obstacle_avoidance":
            summary = pd.concat({
                "contacts per 1000 steps": estimates(ev, "crashes_per_1000_steps", ["scenario", "policy"]).unstack("policy"),
                "coverage (share of free cells)": estimates(ev, "coverage", ["scenario", "policy"]).unstack("policy"),
            }, axis=1)  # fmt: skip
            summary.columns = [f"{metric}: {policy}" for metric, policy in summary.columns]
            lines.append(f"**{protocol}** ({seeds}). Greedy evaluation, {shape}; {interval}:\n")
            lines.append(summary.to_markdown() + "\n")
            by_run = avoidance_by_run(ev)
            short = {"crashes per 1000 steps": "contacts ", "coverage / random": "cover ", "verdict": ""}
            by_run.columns = [short[metric] + name for metric, name in by_run.columns]
            lines.append(
                "Per run: `contacts` per 1000 steps (mean over episodes), and `cover`: mean coverage as a multiple of "
                "the random policy's; `safe`: at most 2 contacts per 1000 steps on every map; `explores`: at least "
                "1.5 times random's coverage on every map.\n"
            )
            lines.append(by_run.to_markdown() + "\n")
        elif task == "foraging":
            budget = int(ev.steps.max())
            done = ev.assign(all_food=ev.steps_to_all_food.notna().astype(float), to_all=ev.steps_to_all_food.fillna(budget))
            summary = pd.DataFrame({
                "food eaten per episode": estimates(done, "food_collected", ["policy"]),
                "share of episodes eating all": estimates(done, "all_food", ["policy"]),
                f"steps to all food (an unfinished episode counts {budget})": estimates(done, "to_all", ["policy"], digits=0),
            })  # fmt: skip
            first, last = runs[runs.epoch == runs.epoch.min()], runs[runs.epoch == runs.epoch.max()]
            lines.append(
                f"**{protocol}** ({seeds}). Training: food eaten per epoch, mean over seeds, {first.food_collected.mean():.1f} "
                f"in the first epoch and {last.food_collected.mean():.1f} in the last. Greedy evaluation, {shape}; {interval}:\n"
            )
            lines.append(summary.to_markdown() + "\n")
        else:
            predators = runs[runs.role == "predator"]
            first, last = predators[predators.epoch == predators.epoch.min()], predators[predators.epoch == predators.epoch.max()]
            ev_pred = ev[ev.role == "predator"]
            captured = ev_pred.groupby(["policy", "run", "episode"], as_index=False).prey_captured.max()
            captured = captured.assign(captured=(captured.prey_captured > 0).astype(float))
            summary = pd.DataFrame({"capture rate (share of episodes)": estimates(captured, "captured", ["policy"])})
            lines.append(
                f"**{protocol}** ({seeds}). Training: the predator saw the prey in {_seen_share(first):.0%} of the first "
                f"epoch's steps and {_seen_share(last):.0%} of the last's (means over seeds). Greedy evaluation, {shape}; {interval}:\n"
            )
            lines.append(summary.to_markdown() + "\n")
            if runs[runs.role == "prey"].learning.any():  # the prey learns: co-training
                curves = runs.pivot_table(index="epoch", columns="role", values="cumulative_reward", aggfunc="mean").round(1)
                lines.append(f"Co-training, cumulative reward per epoch of both sides (mean over {seeds}):\n")
                lines.append(curves.to_markdown() + "\n")
    return lines


def _seen_share(rows: pd.DataFrame) -> float:
    return float((rows.seen_steps / rows.steps).mean())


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
            safe = safe_runs(hardware).iloc[0]
            lines.append(f"Under robobo_hardware, {int(safe.safe)} of {int(safe.runs)} randomized tables crash at most "
                         f"{SAFE_CRASHES:g} times per 1000 steps on every map.\n")  # fmt: skip
        else:
            kept = hardware.groupby("measure").retained.median()
            lines.append("Under robobo_hardware, the randomized tables keep a median of "
                         + ", ".join(f"{v:.0%} of `{k}`" for k, v in kept.items()) + " (target: at least 80 %).\n")  # fmt: skip
    return lines


def _verdicts(tasks, metrics, evaluations) -> dict[str, list]:
    """The paper's claims about each task, checked on its own protocol's runs."""
    found = {}
    for task in tasks:
        paper = PROTOCOLS[task][0]
        table, ev = metrics[task], evaluations[paper]
        found[task] = claims.verdicts(task, table[table.protocol == paper], ev)
    return found


def _write_report(out: Path, tasks, metrics, evaluations, runs, figures, gifs, transfers) -> Path:
    found = _verdicts(tasks, metrics, evaluations)
    seeds = {len(r) for r in runs.values()}
    counted = seeds_phrase(seeds.pop()) if len(seeds) == 1 else "several seeds"
    lines = [
        "# Reproduction report\n",
        f"Made by `marl-robobo reproduce`, {counted} per protocol. Figures are in `figures/`, per-epoch tables in "
        "`metrics_<task>.csv`, greedy evaluations beside the baselines in `evaluation_<task>.csv`. Summaries over "
        "seeds are interquartile means (IQM, the mean of the middle half) with 95 % stratified bootstrap intervals "
        "in brackets.\n",
        "## Summary: the paper's claims\n",
        "Each claim of the paper checked on this run's numbers for the paper's own protocol of each task "
        "(`marl_robobo.experiments.claims` says how each is computed):\n",
    ]
    summary = claims.verdict_table([v for task in tasks for v in found[task]])
    lines.append(summary[["task", "claim", "ours", "verdict"]].rename(columns={"claim": "the paper's result", "ours": "this run"})
                 .to_markdown(index=False) + "\n")  # fmt: skip
    for task in tasks:
        lines.append(f"\n## {task.replace('_', ' ').capitalize()}\n")
        lines.append(f"**The paper:** {PAPER_CLAIMS[task]}\n")
        lines.append(f"**Verdicts** (`{PROTOCOLS[task][0]}`):\n")
        table = claims.verdict_table(found[task])
        lines.append(table[["claim", "ours", "verdict", "basis"]].rename(columns={"ours": "this run", "basis": "computed as"})
                     .to_markdown(index=False) + "\n")  # fmt: skip
        lines.append("**This run:**\n")
        lines.extend(_measured(task, metrics[task], evaluations))
        lines.append("Figures: " + ", ".join(f"[{p.stem}](figures/{p.name})" for p in figures[task]) + "\n")
        seed, _ = runs[SHOWN[task]][0]
        lines.append(f"Trained agent: [{gifs[task].name}]({gifs[task].name}), the greedy table of `{SHOWN[task]}`, "
                     f"seed {seed}, on `{GIF_SCENARIOS[task]}`.\n")  # fmt: skip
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
