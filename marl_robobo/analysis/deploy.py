"""The figure of a deploy run: what the robot read, what the table decided and sent, and how old
the data it decided on was, step by step, from the run's ``deploy.csv`` (and ``summary.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from marl_robobo.sim.geometry import IR_NAMES

_AGES = (("link_age", "any status"), ("ir_age", "IR status"), ("frame_age", "camera frame"))


def load_deploy_log(folder: str | Path) -> tuple[pd.DataFrame, dict]:
    """A deploy log folder's ``deploy.csv`` as a table, and its ``summary.json`` (empty while a
    run is still going or when it was cut off before writing one)."""
    folder = Path(folder)
    if not (folder / "deploy.csv").is_file():
        raise FileNotFoundError(f"no deploy.csv in {folder}: give the folder `marl-robobo deploy --log` wrote")
    summary = folder / "summary.json"
    return pd.read_csv(folder / "deploy.csv"), json.loads(summary.read_text()) if summary.is_file() else {}


def plot_deploy(log: pd.DataFrame, summary: dict | None = None, limits: dict[str, float] | None = None,
                states: list[str] | None = None):
    """Four panels over the run's control steps: the eight IR readings (a symmetric log scale:
    a reading of 0 to some thousands), the state the table saw in its action's colour (the
    table's ``states`` in order where given, those never seen included; else as they came), the
    wheel commands sent, and the age of the data each step decided on (with ``limits``, by
    column name, the age that stops a run, dashed) with the loop's latency. The title gives the
    summary's outcome and, on a fake robot, its crashes, food and captures."""
    summary = summary or {}
    fig, (ir, seen, wheels, ages) = plt.subplots(4, 1, figsize=(11, 10), sharex=True,
                                                 gridspec_kw={"height_ratios": [3, 2, 1.4, 1.6]})  # fmt: skip
    step = log.step
    outside = {"fontsize": 7, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}
    for name in IR_NAMES:
        ir.plot(step, log[f"ir_{name}"], linewidth=0.9, label=name)
    ir.set_yscale("symlog", linthresh=10)
    ir.set_ylabel("IR reading")
    ir.legend(**outside)

    order = list(states) if states else []
    order += [s for s in dict.fromkeys(log.state) if s not in order]
    actions = list(dict.fromkeys(log.action))
    colours = dict(zip(actions, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4))
    for action in actions:
        rows = log.action == action
        seen.scatter(step[rows], log.state[rows].map(order.index), s=8, color=colours[action], label=action)
    seen.set_yticks(range(len(order)), order, fontsize=7)
    seen.set_ylim(-0.5, len(order) - 0.5)
    seen.set_ylabel("state")
    if actions:
        seen.legend(title="action", title_fontsize=7, **outside)

    wheels.step(step, log.left, where="post", linewidth=0.9, label="left")
    wheels.step(step, log.right, where="post", linewidth=0.9, linestyle="--", label="right")
    wheels.axhline(0, color="grey", linewidth=0.6)
    wheels.set_ylabel("wheel command")
    wheels.legend(**outside)

    for column, label in _AGES:
        if log[column].fillna(0).any():  # a task without a camera logs its frame age as 0
            line = ages.plot(step, log[column], linewidth=0.9, label=label)[0]
            if limits and column in limits:
                ages.axhline(limits[column], color=line.get_color(), linestyle="--", linewidth=0.8, label=f"{label}: limit")
    ages.set_ylabel("data age (s)")
    ages.set_xlabel("control step")
    latency = ages.twinx()
    latency.plot(step, log.latency_ms, color="black", linewidth=0.6, alpha=0.5, label="loop latency (ms)")
    latency.set_ylabel("latency (ms)")
    handles = ages.get_legend_handles_labels()[0] + latency.get_legend_handles_labels()[0]
    ages.legend(handles, [h.get_label() for h in handles], **{**outside, "bbox_to_anchor": (1.1, 1.0)})

    title = f"Deploy: {len(log)} step{'s' * (len(log) != 1)}"
    if len(log) > 1:
        title += f" in {log.time.iloc[-1] - log.time.iloc[0]:.0f} s"
    if summary.get("stopped_by") or summary.get("outcome"):
        title += f", {summary.get('stopped_by') or summary['outcome']}"  # what ended it: the steps, Ctrl-C, stale data, ...
    on_fake = [f"{summary[key]} {one if summary[key] == 1 else many}" for key, one, many in
               (("simulated_crashes", "crash", "crashes"), ("simulated_captures", "capture", "captures")) if key in summary]  # fmt: skip
    if "simulated_food_eaten" in summary:
        on_fake.append(f"{summary['simulated_food_eaten']} of {summary['simulated_food']} food items eaten")
    if on_fake:
        title += "; on the fake robot " + ", ".join(on_fake)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
