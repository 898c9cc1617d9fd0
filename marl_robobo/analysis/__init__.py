"""Analysis of training runs: loading run logs and the paper's figures, for notebooks and the CLI."""

from marl_robobo.analysis.plots import FIGURES, learning_curve, load_runs, plot_figure

__all__ = ["FIGURES", "learning_curve", "load_runs", "plot_figure"]
