"""The transfer figure: every table's score under a reality profile against its nominal score."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.lines import Line2D

from marl_robobo.experiments.transfer import rank_correlations


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def correlation_title(cell: pd.DataFrame) -> str:
    """What a panel's title says of the rank correlation of its points (one measure and
    profile): Spearman's across runs, map by map, as ``transfer_correlation.csv`` holds it.
    Points of different maps are not ranked together: a map's own difficulty, nominal and
    perturbed alike, would pass for a correlation."""
    correlations = rank_correlations(cell) if len(cell) else pd.DataFrame({"runs": [0], "spearman": [np.nan]})
    rhos = correlations.spearman.dropna()
    if rhos.empty:
        return "no Spearman (under 3 runs)" if correlations.runs.max() < 3 else "no Spearman (a side's scores all equal)"
    if len(correlations) == 1:
        return f"Spearman {rhos.iloc[0]:.2f} across runs"
    maps = "" if len(rhos) == len(correlations) else f" ({len(rhos)} of {len(correlations)} maps)"
    return f"Spearman per map: {rhos.min():.2f} to {rhos.max():.2f}, median {rhos.median():.2f}{maps}"


def plot_transfer(table: pd.DataFrame):
    """One panel per measure (rows) and profile (columns): each point a run on one scenario,
    nominal score across, perturbed score up, coloured by protocol (and, with up to eight
    scenarios, marked by scenario); on the diagonal a table keeps all it had. The title gives
    Spearman's rank correlation across runs, map by map (see :func:`correlation_title`)."""
    measures, profiles = list(dict.fromkeys(table.measure)), list(dict.fromkeys(table.profile))
    protocols = list(dict.fromkeys(table.protocol))
    colours = dict(zip(protocols, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4))
    scenarios = list(dict.fromkeys(table.scenario))
    # A marker per map where there are few (the built-in maps); held-out generated maps, many, share one.
    markers = dict(zip(scenarios, MARKERS)) if 1 < len(scenarios) <= len(MARKERS) else {}
    fig, axes = plt.subplots(len(measures), len(profiles), figsize=(4.6 * len(profiles), 3.8 * len(measures)), squeeze=False)
    for row, measure in enumerate(measures):
        for col, profile in enumerate(profiles):
            ax, cell = axes[row][col], table[(table.measure == measure) & (table.profile == profile)]
            for protocol, points in cell.groupby("protocol", sort=False):
                runs, maps = points.run.nunique(), points.scenario.nunique()
                label = f"{protocol} ({runs} run{'s' * (runs != 1)} x {maps} map{'s' * (maps != 1)})"
                for scenario, on_map in points.groupby("scenario", sort=False):
                    ax.scatter(on_map.nominal, on_map.perturbed, s=18, alpha=0.75, color=colours[protocol],
                               marker=markers.get(scenario, "o"), label=label)  # fmt: skip
                    label = None
            values = np.concatenate([cell.nominal.to_numpy(), cell.perturbed.to_numpy()])
            low, high = (float(values.min()), float(values.max())) if len(values) else (0.0, 1.0)
            ax.plot([low, high], [low, high], color="grey", linewidth=0.8, linestyle="--")
            better = cell.better.iloc[0] if len(cell) else ""
            ax.set_title(f"{measure} ({better} is better)\nunder {profile}\n{correlation_title(cell)}", fontsize=9)
            ax.set_xlabel("nominal")
            ax.set_ylabel(f"under {profile}")
            ax.legend(fontsize=7)
    episodes = int(table.episodes.iloc[0]) if len(table) else 0
    fig.suptitle(f"Transfer: each point one table on one map, {episodes} episodes each", fontsize=10)
    if markers:
        handles = [Line2D([], [], color="grey", marker=marker, linestyle="", label=scenario) for scenario, marker in markers.items()]
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.04, 1, 1))
    else:
        fig.tight_layout()
    return fig
