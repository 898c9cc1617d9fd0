"""Cross-play figures: the capture-rate and time-to-capture grids of co-training's
snapshots, the arms race over training, and the final sides against fixed opponents."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from marl_robobo.experiments.crossplay import capture_grid


def plot_grids(table: pd.DataFrame):
    """Per protocol (columns), the capture rate (top: the share of the prey caught) and the
    median time until every prey is caught (bottom) of every predator snapshot against every
    prey snapshot of the same run."""
    rates, times = capture_grid(table, "captured"), capture_grid(table, "time_to_capture")
    protocols = list(rates)
    fig, axes = plt.subplots(2, len(protocols), figsize=(4.6 * len(protocols), 7.6), squeeze=False, layout="constrained")
    runs = table.groupby("protocol").run.nunique()
    for col, protocol in enumerate(protocols):
        for row, (grid, title, cmap, vmax) in enumerate(((rates[protocol], "capture rate (share of the prey caught)", "viridis", 1.0),
                                                         (times[protocol], "median steps until every prey is caught\n(some left free: the budget)", "magma_r", None))):  # fmt: skip
            ax = axes[row][col]
            image = ax.imshow(grid.to_numpy(dtype=float), origin="lower", cmap=cmap, vmin=0.0, vmax=vmax, aspect="auto")
            ax.set_xticks(range(grid.shape[1]), grid.columns)
            ax.set_yticks(range(grid.shape[0]), grid.index)
            for (i, j), value in np.ndenumerate(grid.to_numpy(dtype=float)):
                r, g, b, _ = image.cmap(image.norm(value))
                ink = "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"  # legible on the cell's colour
                ax.text(j, i, f"{value:.2f}" if vmax else f"{value:.0f}", ha="center", va="center", fontsize=7, color=ink)
            ax.set_xlabel("prey: epoch of its snapshot")
            ax.set_ylabel("predator: epoch of its snapshot")
            ax.set_title(f"{protocol}\n{title}\n({runs[protocol]} runs, greedy episodes pooled)", fontsize=9)
            fig.colorbar(image, ax=ax, shrink=0.8)
    return fig


def plot_arms_race(table: pd.DataFrame):
    """Who beats whom over training, per protocol: the capture rate of each snapshot's
    predator against the prey of the same snapshot, of the one before, and of the one after.
    A predator that catches the earlier prey more often than the later one faces a prey that
    learned; one that catches the later prey as often, a prey that did not."""
    rates = capture_grid(table, "captured")
    fig, axes = plt.subplots(1, len(rates), figsize=(5 * len(rates), 3.8), squeeze=False, layout="constrained")
    for ax, (protocol, grid) in zip(axes[0], rates.items()):
        epochs = list(grid.index)
        for shift, label, style in ((0, "against the same snapshot's prey", "-o"), (-1, "against the previous snapshot's prey", "--s"),
                                    (1, "against the next snapshot's prey", ":^")):  # fmt: skip
            points = [(e, grid.loc[e, epochs[k + shift]]) for k, e in enumerate(epochs) if 0 <= k + shift < len(epochs)]
            if points:
                ax.plot(*zip(*points), style, label=label, markersize=4)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("predator: epoch of its snapshot")
        ax.set_ylabel("capture rate")
        ax.set_title(f"Arms race: {protocol}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def plot_fixed_opponents(table: pd.DataFrame):
    """The final predators' capture rate against each scripted or random prey, and the final
    prey's escape rate against a random and a Braitenberg predator, per protocol (mean over
    runs, whiskers from the lowest to the highest run)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
    for ax, kind, opponent, value, ylabel in ((axes[0], "fixed prey", "prey", "captured", "capture rate of the final predator"),
                                              (axes[1], "fixed predator", "predator", "escaped", "escape rate of the final prey")):  # fmt: skip
        rows = table[table.kind == kind].assign(escaped=lambda t: 1.0 - t.captured)
        per_run = rows.groupby(["protocol", opponent, "run"])[value].mean()
        stats = per_run.groupby(["protocol", opponent]).agg(["mean", "min", "max"])
        mean = stats["mean"].unstack("protocol")
        low, high = (mean - stats["min"].unstack("protocol")), (stats["max"].unstack("protocol") - mean)
        mean.plot.bar(ax=ax, yerr=[[low[c].values, high[c].values] for c in mean.columns], capsize=3, rot=0)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel(ylabel)
        ax.set_xlabel(f"fixed {opponent}")
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    fig.suptitle("Final tables against fixed opponents: bar, mean over runs; whiskers, lowest to highest run", fontsize=10)
    return fig
