"""The transfer figure: every table's score under a reality profile against its nominal score."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from marl_robobo.experiments.transfer import spearman


def plot_transfer(table: pd.DataFrame):
    """One panel per measure (rows) and profile (columns): each point a run on one scenario,
    nominal score across, perturbed score up, coloured by protocol; on the diagonal a table
    keeps all it had. The title gives Spearman's rank correlation over the points."""
    measures, profiles = list(dict.fromkeys(table.measure)), list(dict.fromkeys(table.profile))
    protocols = list(dict.fromkeys(table.protocol))
    colours = dict(zip(protocols, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4))
    fig, axes = plt.subplots(len(measures), len(profiles), figsize=(4.2 * len(profiles), 3.6 * len(measures)), squeeze=False)
    for row, measure in enumerate(measures):
        for col, profile in enumerate(profiles):
            ax, cell = axes[row][col], table[(table.measure == measure) & (table.profile == profile)]
            for protocol, points in cell.groupby("protocol", sort=False):
                runs, maps = points.run.nunique(), points.scenario.nunique()
                ax.scatter(points.nominal, points.perturbed, s=18, alpha=0.75, color=colours[protocol],
                           label=f"{protocol} ({runs} run{'s' * (runs != 1)} x {maps} map{'s' * (maps != 1)})")  # fmt: skip
            values = np.concatenate([cell.nominal.to_numpy(), cell.perturbed.to_numpy()])
            low, high = (float(values.min()), float(values.max())) if len(values) else (0.0, 1.0)
            ax.plot([low, high], [low, high], color="grey", linewidth=0.8, linestyle="--")
            rho = spearman(cell.nominal, cell.perturbed)
            better = cell.better.iloc[0] if len(cell) else ""
            if not np.isnan(rho):
                correlation = f"Spearman {rho:.2f}"
            elif len(cell) < 3:
                correlation = "no Spearman (under 3 points)"
            else:
                correlation = "no Spearman (a side's scores all equal)"
            ax.set_title(f"{measure} ({better} is better)\nunder {profile}: {correlation}", fontsize=9)
            ax.set_xlabel("nominal")
            ax.set_ylabel(f"under {profile}")
            ax.legend(fontsize=7)
    episodes = int(table.episodes.iloc[0]) if len(table) else 0
    fig.suptitle(f"Transfer: each point one table on one map, {episodes} episodes each", fontsize=10)
    fig.tight_layout()
    return fig
