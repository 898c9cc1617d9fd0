"""Analysis of training runs: loading run logs and the paper's figures, for notebooks and the CLI."""

import os
from pathlib import Path

from marl_robobo.analysis.plots import FIGURES, learning_curve, load_runs, plot_figure

__all__ = ["FIGURES", "learning_curve", "load_runs", "plot_figure", "results_folder"]


def results_folder(name: str = "results") -> Path:
    """The results folder a notebook reads: ``$MARL_ROBOBO_RESULTS`` where it is set, else
    ``results/`` here or one folder up (a notebook run from ``notebooks/`` finds the results of
    ``marl-robobo reproduce --out results`` run at the top of the checkout)."""
    if os.environ.get("MARL_ROBOBO_RESULTS"):
        return Path(os.environ["MARL_ROBOBO_RESULTS"])
    for folder in (Path(name), Path("..") / name):
        if (folder / "runs").is_dir():
            return folder
    raise FileNotFoundError(f"no {name}/runs here or one folder up: run `marl-robobo reproduce --out {name}` first, "
                            "or set MARL_ROBOBO_RESULTS to a results folder")  # fmt: skip
