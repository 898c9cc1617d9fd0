"""The paper's figures, remade from run logs: learning curves averaged over seeds, with a band.

Every figure is data here (:data:`FIGURES`), drawn by :func:`plot_figure`, so a notebook and
``marl-robobo reproduce`` draw the same thing from the same tidy tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.ticker import MaxNLocator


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


def learning_curve(ax, table: pd.DataFrame, metric: str, x: str = "epoch", label: str | None = None, colour=None):
    """Mean over seeds against ``x``, with a band from the lowest to the highest seed."""
    grouped = table.groupby(x)[metric]
    mean, low, high = grouped.mean(), grouped.min(), grouped.max()
    line = ax.plot(mean.index, mean.values, marker="o", markersize=3, label=label, color=colour)[0]
    ax.fill_between(mean.index, low.values, high.values, alpha=0.2, color=line.get_color(), linewidth=0)
    return line


@dataclass(frozen=True)
class Figure:
    name: str  # file stem, e.g. fig1a
    title: str
    metric: str
    ylabel: str
    protocol: str  # whose runs it draws
    by_stage: bool = False  # one curve per map, against the epoch within the map (Fig. 1)
    role: str | None = None  # predator-prey: whose rows


FIGURES: tuple[Figure, ...] = (
    Figure("fig1a", "Crashes per epoch, per map", "crashes", "crashes (contacts begun)", "obstacle_avoidance", True),
    Figure("fig1b", "Bad decisions per epoch, per map", "bad_decisions", "bad decisions", "obstacle_avoidance", True),
    Figure("fig1c", "Cumulative reward, obstacle avoidance", "cumulative_reward", "cumulative reward", "obstacle_avoidance", True),
    Figure("fig1d", "Coverage per epoch, per map (ours)", "coverage", "share of free 10 cm cells visited", "obstacle_avoidance", True),
    Figure("fig2a", "Cumulative reward, foraging", "cumulative_reward", "cumulative reward", "foraging"),
    Figure("fig2b", "Food collected per epoch", "food_collected", "food items eaten", "foraging"),
    Figure("fig2c", "Steps per food item", "steps_per_food", "steps per item", "foraging"),
    Figure("fig3a", "Steps the prey was seen", "seen_steps", "steps", "predator_prey", role="predator"),
    Figure("fig3b", "Steps the prey was seen close", "seen_close_steps", "steps", "predator_prey", role="predator"),
    Figure("fig3c", "Longest run of consecutive sightings", "longest_seen_run", "steps", "predator_prey", role="predator"),
    Figure("fig3d", "Cumulative reward, predator", "cumulative_reward", "cumulative reward", "predator_prey", role="predator"),
    Figure("fig3e", "Captures per epoch (ours)", "captures", "prey captured", "predator_prey", role="predator"),
)


def plot_figure(figure: Figure, runs: pd.DataFrame, compare: dict[str, pd.DataFrame] | None = None, ax=None):
    """Draw one figure from the runs of its protocol; ``compare`` adds runs of other protocols
    (label: table) as further curves. Returns the matplotlib figure."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    else:
        fig = ax.figure
    tables = {figure.protocol: runs, **(compare or {})}
    for label, table in tables.items():
        if figure.role is not None:
            table = table[table.role == figure.role]
        if table.empty:
            continue
        if figure.by_stage:
            prefix = f"{label}: " if compare else ""
            for scenario, stage in table.groupby("scenario", sort=False):
                learning_curve(ax, stage, figure.metric, x="stage_epoch", label=f"{prefix}{scenario}")
            ax.set_xlabel("epoch on the map")
        else:
            learning_curve(ax, table, figure.metric, label=label)
            ax.set_xlabel("epoch")
    ax.set_title(figure.title)
    ax.set_ylabel(figure.ylabel)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    return fig


def plot_baselines(evaluation: pd.DataFrame, metric: str, ylabel: str, title: str, ax=None):
    """Greedy evaluation of learned tables beside the baselines: the mean per policy and
    scenario, with bars from the lowest to the highest seed's mean."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 3.8), layout="constrained")
    else:
        fig = ax.figure
    per_seed = evaluation.groupby(["scenario", "policy", "seed"])[metric].mean()
    summary = per_seed.groupby(["scenario", "policy"]).agg(["mean", "min", "max"]).unstack("policy")
    mean = summary["mean"]
    spread = [[(mean - summary["min"])[p].fillna(0).values, (summary["max"] - mean)[p].fillna(0).values] for p in mean.columns]
    mean.plot.bar(ax=ax, yerr=spread, capsize=3, rot=0)
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    ax.set_xlabel("")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(title="policy", fontsize=7)
    return fig
