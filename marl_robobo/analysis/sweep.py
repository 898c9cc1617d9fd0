"""The sweep figure: each measure against each swept setting, with intervals over runs."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd


def plot_sweep(table: pd.DataFrame, axes: list[str], measures: list[str]):
    """One panel per measure (rows) and swept setting (columns): the mean over every finished
    run with that value (all seeds, and every value of the other settings), with a 95 %
    interval (1.96 standard errors); failed runs are left out and counted in the title."""
    ok = table[table.status == "ok"]
    failed = int((table.status != "ok").sum())
    fig, grid = plt.subplots(len(measures), len(axes), figsize=(4.0 * len(axes), 3.2 * len(measures)), squeeze=False)
    for row, measure in enumerate(measures):
        for col, key in enumerate(axes):
            ax = grid[row][col]
            grouped = ok.groupby(key)[measure]
            mean, sem, count = grouped.mean(), grouped.sem().fillna(0.0), grouped.size()
            positions = np.arange(len(mean))
            ax.errorbar(positions, mean.values, yerr=1.96 * sem.values, marker="o", capsize=4)
            ax.set_xticks(positions, [str(v) for v in mean.index])
            ax.set_xlabel(key)
            ax.set_ylabel(measure)
            ax.set_title(f"{measure}: mean, 95 % interval\n({int(count.min())}-{int(count.max())} runs a point)", fontsize=9)
    fig.suptitle(f"Sweep: {len(ok)} runs" + (f", {failed} failed (left out)" if failed else ""), fontsize=10)
    fig.tight_layout()
    return fig
