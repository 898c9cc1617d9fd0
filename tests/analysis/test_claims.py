"""The verdict logic on hand-made metrics (a claim that holds, one that fails), the statistics
behind it, and the figures' honesty about seeds, restarts and missing values."""

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

from marl_robobo.analysis.plots import FIGURES, learning_curve, plot_figure
from marl_robobo.analysis.stats import bootstrap, estimates, iqm, seeds_phrase
from marl_robobo.experiments import claims

MAPS = ("oa_walls", "oa_obstacles", "oa_maze")


def avoidance_metrics(crashes_by_map: dict, bad_change: dict, seeds: int = 4) -> pd.DataFrame:
    """Five epochs per map; crashes constant per map (plus a seed wobble), bad decisions
    moving linearly by ``bad_change[map]`` from first to last epoch, reward falling then rising."""
    rows = []
    for seed in range(seeds):
        epoch = 0
        for m in MAPS:
            for e in range(5):
                rows.append({"protocol": "obstacle_avoidance", "seed": seed, "scenario": m, "epoch": epoch, "stage_epoch": e,
                             "ir_near_max": crashes_by_map[m] + 0.1 * seed, "bad_decisions": 20 + bad_change[m] * e / 4,
                             "cumulative_reward": (epoch - 6) ** 2 + seed, "steps": 1000})  # fmt: skip
                epoch += 1
    return pd.DataFrame(rows)


def verdicts_by_claim(found):
    return {v.claim.split(" (")[0]: v.verdict for v in found}


def test_obstacle_avoidance_claims_that_hold():
    metrics = avoidance_metrics({"oa_walls": 1, "oa_obstacles": 6, "oa_maze": 3}, {"oa_walls": -4, "oa_obstacles": 0.5, "oa_maze": -0.5})
    found = verdicts_by_claim(claims.obstacle_avoidance(metrics, pd.DataFrame({"policy": []})))
    assert found["cumulative reward falls in the first epochs, then rises"] == claims.HOLDS
    assert found["crashes are lowest on map"] == claims.HOLDS
    assert found["crashes rise on map"] == claims.HOLDS and found["crashes fall on map"] == claims.HOLDS
    assert found["bad decisions fall over map"] == claims.HOLDS
    assert found["bad decisions stay level on oa_obstacles"] == claims.HOLDS
    assert found["bad decisions stay level on oa_maze"] == claims.HOLDS


def test_obstacle_avoidance_claims_that_fail():
    metrics = avoidance_metrics({"oa_walls": 6, "oa_obstacles": 2, "oa_maze": 4}, {"oa_walls": 4, "oa_obstacles": -15, "oa_maze": 15})
    metrics["cumulative_reward"] = metrics.epoch * 10.0  # rises from the start
    found = verdicts_by_claim(claims.obstacle_avoidance(metrics, pd.DataFrame({"policy": []})))
    assert found["cumulative reward falls in the first epochs, then rises"] == claims.FAILS
    for claim in ("crashes are lowest on map", "crashes rise on map", "crashes fall on map", "bad decisions fall over map",
                  "bad decisions stay level on oa_obstacles", "bad decisions stay level on oa_maze"):  # fmt: skip
        assert found[claim] == claims.FAILS, claim
    assert found["the result is below expectations"] == claims.NOT_COMPARABLE


def foraging_tables(reward_slope: float, steps_to_all: float | None, per_food_change: float):
    metrics = pd.DataFrame([
        {"seed": s, "epoch": e, "cumulative_reward": 100 + reward_slope * e + s, "steps_per_food": 500 + per_food_change * e / 9,
         "steps_budget": 1000, "steps": 1000}
        for s in range(3) for e in range(10)
    ])  # fmt: skip
    evaluation = pd.DataFrame([
        {"policy": "learned", "seed": 1000 + s, "scenario": "foraging", "episode": k, "steps": 1000, "food_collected": 7,
         "steps_to_all_food": steps_to_all}
        for s in range(3) for k in range(4)
    ])  # fmt: skip
    return metrics, evaluation


def test_foraging_claims_hold_and_fail():
    found = verdicts_by_claim(claims.foraging(*foraging_tables(50.0, 520.0, -300.0)))
    assert found["cumulative reward rises linearly"] == claims.HOLDS
    assert found["after learning, all food is collected"] == claims.HOLDS
    assert found["all food in a little over half of the 1000 steps"] == claims.HOLDS
    assert found["steps per food item fall over training"] == claims.HOLDS
    found = verdicts_by_claim(claims.foraging(*foraging_tables(-50.0, None, 300.0)))
    assert found["cumulative reward rises linearly"] == claims.FAILS
    assert found["after learning, all food is collected"] == claims.FAILS
    assert found["all food in a little over half of the 1000 steps"] == claims.FAILS
    assert found["steps per food item fall over training"] == claims.FAILS


def test_an_epoch_that_ate_nothing_counts_its_budget_not_nothing():
    metrics, evaluation = foraging_tables(50.0, 520.0, -300.0)
    metrics.loc[metrics.epoch == 9, "steps_per_food"] = np.nan  # the last epoch ate nothing
    found = verdicts_by_claim(claims.foraging(metrics, evaluation))
    assert found["steps per food item fall over training"] == claims.FAILS


def chase_tables(share_slope: float, reward_dip: bool, follow: float):
    rows = []
    for s in range(3):
        for e in range(10):
            steps = 500 - 30 * e  # captures shorten the epochs
            share = min(max(0.2 + share_slope * e, 0.0), 1.0)
            reward = (-100 * e if e <= 5 else -500 + 200 * (e - 5)) if reward_dip else 100 * e - 500 * (e > 5)
            rows.append({"seed": s, "epoch": e, "role": "predator", "steps": steps, "seen_steps": share * steps,
                         "seen_close_steps": share * steps / 2, "longest_seen_run": share * steps / 3,
                         "cumulative_reward": reward + s})  # fmt: skip
    evaluation = pd.DataFrame([
        {"policy": policy, "role": "predator", "seed": 1000 + s, "episode": k, "steps": 500,
         "longest_seen_run": 500 * (follow if policy == "learned" else 0.1)}
        for policy in ("learned", "random") for s in range(3) for k in range(2)
    ])  # fmt: skip
    return pd.DataFrame(rows), evaluation


def test_predator_prey_claims_hold_and_fail():
    found = verdicts_by_claim(claims.predator_prey(*chase_tables(0.05, True, 0.5)))
    assert set(found.values()) == {claims.HOLDS}, found
    found = verdicts_by_claim(claims.predator_prey(*chase_tables(-0.01, False, 0.05)))
    assert set(found.values()) == {claims.FAILS}, found


def test_shares_not_counts_judge_a_chase_whose_epochs_shorten():
    # Seen steps fall as captures shorten the epochs, while their share of each epoch grows.
    metrics, evaluation = chase_tables(0.02, True, 0.5)
    counts = metrics.groupby("epoch").seen_steps.mean()
    assert counts.iloc[-1] < counts.iloc[0]
    found = verdicts_by_claim(claims.predator_prey(metrics, evaluation))
    assert found["steps the prey is seen, as a share of the epoch, grow"] == claims.HOLDS


def test_iqm_and_its_bootstrap():
    assert iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)  # the middle half, one odd seed left out
    a, b = bootstrap([1.0, 2.0, 3.0, 9.0]), bootstrap([1.0, 2.0, 3.0, 9.0])
    assert a == b and a.low <= a.value <= a.high and a.low < a.high
    one = bootstrap([4.0])
    assert (one.value, one.low, one.high, one.n) == (4.0, 4.0, 4.0, 1) and "1 seed, no interval" in one.format()
    with pytest.raises(ValueError, match="NaN"):
        bootstrap([1.0, np.nan])
    with pytest.raises(ValueError, match="one stratum label per score"):
        bootstrap([1.0, 2.0], strata=[0, 1, 2])
    assert seeds_phrase(1) == "1 seed" and seeds_phrase(3) == "3 seeds"


def test_a_stratified_bootstrap_keeps_each_stratum_whole():
    # Two maps, each with one score repeated: every stratified resample holds two of each.
    values, maps = [1.0, 1.0, 9.0, 9.0], ["a", "a", "b", "b"]
    stratified = bootstrap(values, strata=maps, statistic=np.mean)
    assert stratified.low == stratified.high == 5.0
    plain = bootstrap(values, statistic=np.mean)
    assert plain.low < 5.0 < plain.high


def test_the_mean_and_median_resample_in_one_go_as_one_by_one():
    values = np.random.default_rng(3).exponential(2.0, size=23)
    for statistic in (np.mean, np.median):
        at_once, one_by_one = bootstrap(values, statistic=statistic), bootstrap(values, statistic=lambda row, f=statistic: f(row))
        assert (at_once.value, at_once.low, at_once.high) == pytest.approx((one_by_one.value, one_by_one.low, one_by_one.high), rel=1e-12)
        assert at_once.low < at_once.value < at_once.high


def test_estimates_average_each_run_before_the_iqm():
    table = pd.DataFrame({"policy": ["learned"] * 6, "run": [0, 0, 0, 1, 1, 2], "x": [1.0, 1.0, 4.0, 3.0, 3.0, 2.0]})
    text = estimates(table, "x", ["policy"]).loc["learned"]
    assert text.startswith(f"{iqm([2.0, 3.0, 2.0]):.2f} [")


def test_a_curve_counts_seeds_not_restarts_and_marks_what_is_missing():
    table = pd.DataFrame([{"seed": s, "restart": r, "epoch": e, "steps_per_food": np.nan if (s, e) == (1, 2) else 100.0 + r}
                          for s in range(2) for r in range(3) for e in range(4)])  # fmt: skip
    fig, ax = matplotlib.pyplot.subplots()
    learning_curve(ax, table, "steps_per_food", label="refined", missing="ate nothing")
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["refined (2 seeds)", "ate nothing: up to 1 of 2 seeds"]
    matplotlib.pyplot.close(fig)


def test_rewards_of_different_protocols_get_one_panel_each_and_chase_counts_become_shares():
    reward = next(f for f in FIGURES if f.name == "fig3d")
    metrics, _ = chase_tables(0.05, True, 0.5)
    fig = plot_figure(reward, metrics, {"predator_prey_capture": metrics})
    assert len(fig.axes) == 2 and [a.get_title() for a in fig.axes] == ["predator_prey", "predator_prey_capture"]
    seen = next(f for f in FIGURES if f.name == "fig3a")
    fig = plot_figure(seen, metrics)
    values = fig.axes[0].lines[0].get_ydata()
    assert np.all((0 <= values) & (values <= 1)) and values[-1] > values[0]
    crash = next(f for f in FIGURES if f.name == "fig1a")
    assert crash.metric == "ir_near_max"  # the paper's crash, an IR reading near its maximum
    matplotlib.pyplot.close("all")
