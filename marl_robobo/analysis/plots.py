"""The paper's figures, remade from run logs: learning curves averaged over seeds, with a band.

Every figure is data here (:data:`FIGURES`), drawn by :func:`plot_figure`, so a notebook and
``marl-robobo reproduce`` draw the same thing from the same tidy tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.ticker import MaxNLocator

from marl_robobo.analysis.stats import seeds_phrase


def load_runs(folder: str | Path, protocol: str | None = None) -> pd.DataFrame:
    """Every ``metrics.csv`` under ``folder`` (one run directory each), as one tidy table. A
    refined run's metrics already hold its restarts', so its ``restart<k>/`` folders are skipped."""
    paths = [p for p in sorted(Path(folder).glob("**/metrics.csv")) if not _restart_of_a_run(p.parent)]
    frames = [pd.read_csv(p) for p in paths]
    if not frames:
        raise FileNotFoundError(f"no metrics.csv under {folder}")
    table = pd.concat(frames, ignore_index=True)
    return table if protocol is None else table[table.protocol == protocol].reset_index(drop=True)


def save_figure(fig, path: Path) -> Path:
    """Write a figure as an image and close it."""
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _restart_of_a_run(folder: Path) -> bool:
    return folder.name.startswith("restart") and (folder.parent / "metrics.csv").exists()


def learning_curve(ax, table: pd.DataFrame, metric: str, x: str = "epoch", label: str | None = None, colour=None,
                   missing: str | None = None):  # fmt: skip
    """The mean over seeds against ``x``, with a band from the lowest to the highest seed.

    Rows of one seed at one ``x`` (a refined run's restarts, several agents of one role) are
    averaged first, so that they never count as seeds; the label says over how many seeds.
    With ``missing`` (what a NaN means, say "ate nothing"), the epochs where some seeds have
    no value are marked with a cross at the foot of the axes and the count in the legend,
    rather than dropped in silence."""
    per_seed = table.groupby([x, "seed"])[metric].mean().unstack("seed")
    n = per_seed.shape[1]
    mean, low, high = per_seed.mean(axis=1), per_seed.min(axis=1), per_seed.max(axis=1)
    text = f"{label} ({seeds_phrase(n)})" if label else seeds_phrase(n)
    line = ax.plot(mean.index, mean.values, marker="o", markersize=3, label=text, color=colour)[0]
    ax.fill_between(mean.index, low.values, high.values, alpha=0.2, color=line.get_color(), linewidth=0)
    if missing is not None:
        absent = per_seed.isna().sum(axis=1)
        absent = absent[absent > 0]
        if len(absent):
            ax.plot(absent.index, [0.0] * len(absent), "x", color=line.get_color(), transform=ax.get_xaxis_transform(),
                    clip_on=False, label=f"{missing}: up to {absent.max()} of {n} seeds")  # fmt: skip
    return line


BAND = "line: mean over seeds; band: lowest to highest seed"


@dataclass(frozen=True)
class Figure:
    name: str  # file stem, e.g. fig1a
    title: str
    metric: str
    ylabel: str
    protocol: str  # whose runs it draws
    by_stage: bool = False  # one curve per map, against the epoch within the map (Fig. 1)
    role: str | None = None  # predator-prey: whose rows
    per_step: bool = False  # the metric as a share of the epoch's steps (a capture ends a chase's epoch early)
    own_axes: bool = False  # one panel per protocol: rewards of different reward functions share no axis
    missing: str | None = None  # what an epoch without a value means; marked, not dropped


FIGURES: tuple[Figure, ...] = (
    Figure("fig1a", "Crashes per epoch, per map (the paper's: an IR reading near its maximum)", "ir_near_max",
           "crashes (steps with an IR reading near its maximum)", "obstacle_avoidance", True),
    Figure("fig1b", "Bad decisions per epoch, per map", "bad_decisions", "bad decisions (turns towards an obstacle)", "obstacle_avoidance", True),
    Figure("fig1c", "Cumulative reward, obstacle avoidance", "cumulative_reward", "cumulative reward per epoch", "obstacle_avoidance", True),
    Figure("fig1d", "Coverage per epoch, per map (ours)", "coverage", "share of free 10 cm cells visited", "obstacle_avoidance", True),
    Figure("fig1e", "Physical contacts per epoch, per map (ours)", "crashes", "contacts begun with walls or obstacles", "obstacle_avoidance", True),
    Figure("fig2a", "Cumulative reward, foraging", "cumulative_reward", "cumulative reward per epoch", "foraging", own_axes=True),
    Figure("fig2b", "Food collected per epoch", "food_collected", "food items eaten per epoch", "foraging"),
    Figure("fig2c", "Steps per food item", "steps_per_food", "steps per item eaten", "foraging", missing="ate nothing"),
    Figure("fig3a", "Share of the epoch the prey was seen", "seen_steps", "share of the epoch's steps", "predator_prey",
           role="predator", per_step=True),
    Figure("fig3b", "Share of the epoch the prey was seen close", "seen_close_steps", "share of the epoch's steps", "predator_prey",
           role="predator", per_step=True),
    Figure("fig3c", "Longest run of consecutive sightings, as a share of the epoch", "longest_seen_run", "share of the epoch's steps",
           "predator_prey", role="predator", per_step=True),
    Figure("fig3d", "Cumulative reward, predator", "cumulative_reward", "cumulative reward per epoch", "predator_prey",
           role="predator", own_axes=True),
    Figure("fig3e", "Captures per epoch (ours)", "captures", "prey captured per epoch", "predator_prey", role="predator"),
    Figure("fig3f", "Epoch length (a capture ends the epoch)", "steps", "steps in the epoch", "predator_prey", role="predator"),
)


def plot_figure(figure: Figure, runs: pd.DataFrame, compare: dict[str, pd.DataFrame] | None = None, ax=None):
    """Draw one figure from the runs of its protocol; ``compare`` adds runs of other protocols
    (label: table) as further curves, or further panels for a figure with ``own_axes``.
    Returns the matplotlib figure."""
    tables = {figure.protocol: runs, **(compare or {})}
    if figure.role is not None:
        tables = {label: table[table.role == figure.role] for label, table in tables.items()}
    tables = {label: table for label, table in tables.items() if not table.empty}
    if figure.per_step:
        tables = {label: table.assign(**{figure.metric: table[figure.metric] / table.steps}) for label, table in tables.items()}
    panels = len(tables) if figure.own_axes and len(tables) > 1 and ax is None else 1
    if ax is None:
        fig, axes = plt.subplots(1, panels, figsize=(6 if panels == 1 else 4 * panels, 3.8), layout="constrained", squeeze=False)
        axes = list(axes[0])
    else:
        fig, axes = ax.figure, [ax]
    for k, (label, table) in enumerate(tables.items()):
        target = axes[k] if panels > 1 else axes[0]
        if figure.by_stage:
            prefix = f"{label}: " if compare else ""
            for scenario, stage in table.groupby("scenario", sort=False):
                learning_curve(target, stage, figure.metric, x="stage_epoch", label=f"{prefix}{scenario}", missing=figure.missing)
            target.set_xlabel("epoch on the map")
        else:
            learning_curve(target, table, figure.metric, label=label, missing=figure.missing)
            target.set_xlabel("epoch")
        if panels > 1:
            target.set_title(label, fontsize=9)
    for target in axes:
        target.set_ylabel(figure.ylabel)
        target.xaxis.set_major_locator(MaxNLocator(integer=True))
        target.grid(alpha=0.3)
        if target.get_legend_handles_labels()[0]:
            target.legend(fontsize=7)
    if panels > 1:
        fig.suptitle(f"{figure.title} (one panel per reward function)\n{BAND}", fontsize=10)
    else:
        axes[0].set_title(f"{figure.title}\n{BAND}", fontsize=10)
    return fig


def plot_baselines(evaluation: pd.DataFrame, metric: str, ylabel: str, title: str, ax=None):
    """Greedy evaluation of learned tables beside the baselines: the mean per policy and
    scenario of each run's mean, with bars from the lowest to the highest run's."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    else:
        fig = ax.figure
    unit = "run" if "run" in evaluation else "seed"
    per_seed = evaluation.groupby(["scenario", "policy", unit])[metric].mean()
    runs = int(per_seed.groupby(["scenario", "policy"]).size().max())
    summary = per_seed.groupby(["scenario", "policy"]).agg(["mean", "min", "max"]).unstack("policy")
    mean = summary["mean"]
    spread = [[(mean - summary["min"])[p].fillna(0).values, (summary["max"] - mean)[p].fillna(0).values] for p in mean.columns]
    mean.plot.bar(ax=ax, yerr=spread, capsize=3, rot=0)
    ax.set_title(f"{title}\nbar: mean over {runs} runs' means; whiskers: lowest to highest run", fontsize=10)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(title="policy", fontsize=7)
    return fig


def plot_distribution(episodes: pd.DataFrame, metric: str, ylabel: str, title: str, by: str = "policy", ax=None):
    """Every episode's value of ``metric``, one box and strip of points per group of ``by``:
    what a mean hides (a bimodal spread, a few failures)."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    else:
        fig = ax.figure
    groups = [(name, group[metric].dropna().to_numpy()) for name, group in episodes.groupby(by, sort=False)]
    ax.boxplot([values for _, values in groups], showfliers=False, widths=0.5)
    jitter = np.random.default_rng(0)
    for k, (_, values) in enumerate(groups, start=1):
        ax.plot(k + jitter.uniform(-0.15, 0.15, len(values)), values, ".", alpha=0.5, markersize=4)
    ax.set_xticks(range(1, len(groups) + 1), [f"{name}\n({len(values)} episodes)" for name, values in groups], fontsize=8)
    ax.set_title(f"{title}\nbox: quartiles and median; points: episodes", fontsize=10)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    return fig


def plot_survival(episodes: pd.DataFrame, time: str, budget: int, title: str, by: str = "policy", ax=None):
    """Share of episodes whose event (a capture) has not happened by each step: a survival
    curve, with episodes where it never happened censored at ``budget``."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    else:
        fig = ax.figure
    steps = np.arange(budget + 1)
    for name, group in episodes.groupby(by, sort=False):
        times = group[time].to_numpy(dtype=float)  # NaN: no event within the budget
        alive = (np.where(np.isnan(times), np.inf, times)[None, :] > steps[:, None]).mean(axis=1)
        ax.step(steps, alive, where="post", label=f"{name} ({len(times)} episodes)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("step")
    ax.set_ylabel("share of episodes without a capture")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def plot_refinement(refine: pd.DataFrame, title: str, ax=None):
    """Rollout refinement, per seed: each restart's score, then the best policy's score after
    each round of the climbs from it (``refine.csv`` of refined runs, a ``seed`` column added)."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    else:
        fig = ax.figure
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (seed, rows) in enumerate(refine.groupby("seed")):
        colour = colours[k % len(colours)]
        starts = rows[rows.phase == "restart"].set_index("restart").score
        climbs = rows[rows.phase == "round"].groupby(["restart", "round"]).score.max()
        ax.plot(np.zeros(len(starts)), starts.values, "o", color=colour, alpha=0.5, markersize=4)
        for i, restart in enumerate(climbs.index.get_level_values("restart").unique()):
            curve = climbs.loc[restart]
            ax.plot([0, *(curve.index + 1)], [starts[restart], *curve.values], "-", color=colour, marker=".",
                    label=f"seed {seed}" if i == 0 else None)  # fmt: skip
    ax.set_xlabel("round of refinement (0: the restarts' own tables)")
    ax.set_ylabel("policy score (rollouts)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{title}\npoints: every restart; lines: the climbs from the best ones", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig
