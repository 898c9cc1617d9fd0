"""The paper's claims as checks computed from a run's numbers, each with a verdict.

Every claim of the paper's results section becomes one or more precise statements about the
per-epoch metrics (``metrics.csv``) or the greedy evaluation of the paper's own protocol, a
statistic per seed, and a verdict:

- **holds**: the interquartile mean over seeds of the statistic lies on the claim's side;
- **does not hold**: it lies on the other side;
- **not comparable**: the claim is a judgement, or rests on something this simulator does
  differently on purpose (the paper's food placement bug).

Beside each verdict stand the numbers it was computed from, with their unit, the number of
seeds and a 95 % stratified bootstrap interval (:mod:`marl_robobo.analysis.stats`), so a
reader can see when a verdict rests on a difference smaller than the seeds' spread.

The paper's maps (i), (ii), (iii) are the obstacle-avoidance curriculum's three stages, in
order. A crash is the paper's: an IR reading close to its maximum (``ir_near_max``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from marl_robobo.analysis.stats import Estimate, bootstrap, iqm, seeds_phrase
from marl_robobo.sim import load_scenario

HOLDS, FAILS, NOT_COMPARABLE = "holds", "does not hold", "not comparable"

#: "Stayed level": the change from the first to the last epoch on a map within this share of
#: the map's mean (per epoch).
LEVEL_SHARE = 0.25
#: "Rises linearly": a positive slope and at least this Pearson correlation of the mean curve with the epoch.
LINEAR_R = 0.8
#: "A little over half of the 1000 steps", read generously: a median of at most this many steps.
PAPER_STEPS_TO_ALL_FOOD = 600


@dataclass(frozen=True)
class Verdict:
    task: str
    claim: str  # the paper's statement, as checked
    paper: str  # what the paper reports
    ours: str  # this run's number
    verdict: str  # HOLDS, FAILS or NOT_COMPARABLE
    basis: str = ""  # how the number was computed

    def row(self) -> dict[str, str]:
        return {"task": self.task.replace("_", " "), "claim": self.claim, "paper": self.paper, "ours": self.ours,
                "verdict": self.verdict, "basis": self.basis}  # fmt: skip


def per_seed(table: pd.DataFrame, metric: str, x: str = "epoch") -> pd.DataFrame:
    """``metric`` by ``x`` (rows) and seed (columns): a refined run's restarts and several agents
    of one role are averaged within their seed first, so that they never count as seeds."""
    return table.groupby([x, "seed"])[metric].mean().unstack("seed")


def _side(estimate: Estimate, positive: bool) -> str:
    return HOLDS if (estimate.value > 0) == positive and estimate.value != 0 else FAILS


def _change(curve: pd.DataFrame) -> np.ndarray:
    """Per seed, the last row's value less the first's."""
    return (curve.iloc[-1] - curve.iloc[0]).to_numpy(dtype=float)


def _slope(curve: pd.DataFrame) -> np.ndarray:
    """Per seed, the least-squares slope of the curve against its index (per epoch)."""
    x = curve.index.to_numpy(dtype=float)
    x = x - x.mean()
    return ((curve.to_numpy(dtype=float) - curve.mean().to_numpy(dtype=float)) * x[:, None]).sum(axis=0) / (x**2).sum()


def _falls_then_rises(task: str, claim: str, paper: str, curve: pd.DataFrame) -> Verdict:
    mean = curve.mean(axis=1)
    low_epoch = int(mean.idxmin())
    first, low, last = mean.iloc[0], mean.min(), mean.iloc[-1]
    holds = mean.index[0] < low_epoch < mean.index[-1] and first > low and last > low
    ours = f"{first:.0f} at epoch {mean.index[0]}, lowest {low:.0f} at epoch {low_epoch}, {last:.0f} at epoch {mean.index[-1]}"
    basis = f"mean over {seeds_phrase(curve.shape[1])} of the cumulative reward per epoch"
    return Verdict(task, claim, paper, ours, HOLDS if holds else FAILS, basis)


def _difference(task, claim, paper, values, positive: bool, unit: str, what: str, digits: int = 2) -> Verdict:
    estimate = bootstrap(values)
    basis = f"{what}; IQM over {seeds_phrase(estimate.n)} [95 % bootstrap interval]"
    return Verdict(task, claim, paper, estimate.format(digits, unit), _side(estimate, positive), basis)


def obstacle_avoidance(metrics: pd.DataFrame, evaluation: pd.DataFrame) -> list[Verdict]:
    task = "obstacle_avoidance"
    maps = list(dict.fromkeys(metrics.sort_values("epoch").scenario))
    if len(maps) < 3:
        return [Verdict(task, "the three maps", "maps (i), (ii), (iii)", f"{len(maps)} maps trained", NOT_COMPARABLE)]
    crashes = {m: per_seed(metrics[metrics.scenario == m], "ir_near_max", "stage_epoch") for m in maps[:3]}
    bad = {m: per_seed(metrics[metrics.scenario == m], "bad_decisions", "stage_epoch") for m in maps[:3]}
    mean_crashes = {m: c.mean().to_numpy(dtype=float) for m, c in crashes.items()}  # per seed, per epoch
    i, ii, iii = maps[:3]
    verdicts = [_falls_then_rises(task, "cumulative reward falls in the first epochs, then rises",
                                  "falls, then rises", per_seed(metrics, "cumulative_reward"))]  # fmt: skip
    lowest = {m: iqm(v) for m, v in mean_crashes.items()}
    verdicts.append(Verdict(
        task, f"crashes are lowest on map (i) ({i})", "very low on map (i)",
        ", ".join(f"{m} {v:.1f}" for m, v in lowest.items()), HOLDS if min(lowest, key=lowest.get) == i else FAILS,
        f"crashes (IR reading near its maximum) per epoch on each map, IQM over {seeds_phrase(len(mean_crashes[i]))}",
    ))  # fmt: skip
    verdicts.append(_difference(task, f"crashes rise on map (ii) ({ii})", "rose on map (ii)", mean_crashes[ii] - mean_crashes[i],
                                True, "per epoch", f"crashes per epoch on {ii} less on {i}"))  # fmt: skip
    verdicts.append(_difference(task, f"crashes fall on map (iii) ({iii})", "fell on map (iii)", mean_crashes[iii] - mean_crashes[ii],
                                False, "per epoch", f"crashes per epoch on {iii} less on {ii}"))  # fmt: skip
    verdicts.append(_difference(task, f"bad decisions fall over map (i) ({i})", "fell slightly on map (i)", _change(bad[i]),
                                False, "per epoch", "bad decisions in the last epoch on the map less the first"))  # fmt: skip
    for m in (ii, iii):
        change = _change(bad[m])
        scale = max(iqm(bad[m].to_numpy(dtype=float)), 1.0)
        estimate = bootstrap(change)
        verdicts.append(Verdict(
            task, f"bad decisions stay level on {m}", "stayed level on maps (ii) and (iii)",
            f"{estimate.format(1, 'per epoch')}, level within +-{LEVEL_SHARE * scale:.1f}",
            HOLDS if abs(estimate.value) <= LEVEL_SHARE * scale else FAILS,
            f"bad decisions in the last epoch on the map less the first; IQM over {seeds_phrase(estimate.n)} [95 % "
            f"bootstrap interval]; level: within {LEVEL_SHARE:.0%} of the map's IQM per epoch",
        ))  # fmt: skip
    learned = evaluation[evaluation.policy == "learned"]
    ours = (f"{learned.crashes_per_1000_steps.mean():.1f} contacts per 1000 steps, coverage {learned.coverage.mean():.0%}"
            if not learned.empty else "no evaluation")  # fmt: skip
    verdicts.append(Verdict(task, "the result is below expectations", "the authors' judgement", ours, NOT_COMPARABLE,
                            "the greedy table's means over maps and episodes"))  # fmt: skip
    return verdicts


def foraging(metrics: pd.DataFrame, evaluation: pd.DataFrame) -> list[Verdict]:
    task = "foraging"
    reward = per_seed(metrics, "cumulative_reward")
    mean = reward.mean(axis=1)
    slope = float(np.polyfit(mean.index.to_numpy(dtype=float), mean.to_numpy(dtype=float), 1)[0]) if len(mean) > 1 else 0.0
    r = float(np.corrcoef(mean.index.to_numpy(dtype=float), mean.to_numpy(dtype=float))[0, 1]) if len(mean) > 2 else float("nan")
    verdicts = [Verdict(
        task, "cumulative reward rises linearly", "rises linearly",
        f"slope {slope:.1f} per epoch, r {r:.2f}", HOLDS if slope > 0 and r >= LINEAR_R else FAILS,
        f"least-squares line through the mean over {seeds_phrase(reward.shape[1])} and Pearson's r; linear: a rising "
        f"line with r >= {LINEAR_R}",
    )]  # fmt: skip
    learned = evaluation[evaluation.policy == "learned"]
    if learned.empty:
        return [*verdicts, Verdict(task, "all food collected after learning", "all food", "no evaluation", NOT_COMPARABLE)]
    total = load_scenario(str(learned.scenario.iloc[0])).food.count
    budget = int(learned.steps.max())
    all_food = learned.assign(done=learned.steps_to_all_food.notna()).groupby("seed").done.mean().to_numpy(dtype=float)
    share = bootstrap(all_food)
    verdicts.append(Verdict(
        task, "after learning, all food is collected", "all food (6 of 7 after its placement bug)",
        share.format(2), HOLDS if share.value >= 0.5 else FAILS,
        f"share of greedy episodes that eat every item; IQM over {seeds_phrase(share.n)} [95 % bootstrap interval]; "
        "holds from 0.5",
    ))  # fmt: skip
    steps = learned.steps_to_all_food.fillna(budget).groupby(learned.seed).median().to_numpy(dtype=float)
    estimate = bootstrap(steps)
    verdicts.append(Verdict(
        task, f"all food in a little over half of the {budget} steps", "a little over half of 1000 steps",
        estimate.format(0, "steps"), HOLDS if estimate.value <= PAPER_STEPS_TO_ALL_FOOD else FAILS,
        f"median steps to all food of each seed's greedy episodes (an unfinished one counts {budget}); IQM over "
        f"{seeds_phrase(estimate.n)} [95 % bootstrap interval]; holds at {PAPER_STEPS_TO_ALL_FOOD} or fewer",
    ))  # fmt: skip
    # An epoch that ate nothing has no steps per food: it counts as its whole budget.
    per_food = metrics.assign(steps_per_food=metrics.steps_per_food.fillna(metrics.steps_budget))
    verdicts.append(_difference(task, "steps per food item fall over training", "fall", _change(per_seed(per_food, "steps_per_food")),
                                False, "steps", "steps per item in the last epoch less the first (an epoch that ate nothing counts its budget)", 0))  # fmt: skip
    verdicts.append(Verdict(task, "the paper stopped at 6 of 7 items", "its placement put food outside the arena",
                            f"{total} of {total} can be eaten", NOT_COMPARABLE, "every item is placed inside the arena"))  # fmt: skip
    return verdicts


def predator_prey(metrics: pd.DataFrame, evaluation: pd.DataFrame) -> list[Verdict]:
    task = "predator_prey"
    predators = metrics[metrics.role == "predator"]
    reward = per_seed(predators, "cumulative_reward")
    epochs = reward.index
    half = reward.loc[: epochs[len(epochs) // 2]]
    verdicts = [_difference(task, "cumulative reward falls in the first half", "falls in the first half", _change(half), False,
                            "", f"cumulative reward in epoch {half.index[-1]} less epoch {half.index[0]}", 0)]  # fmt: skip
    verdicts.append(_difference(task, "cumulative reward rises in the last five epochs", "rises in the last five epochs",
                                _slope(reward.iloc[-5:]), True, "per epoch", "slope of the cumulative reward over the last five epochs", 0))  # fmt: skip
    # A capture ends the epoch, so the counts are taken as shares of the epoch's steps.
    for column, what, paper in (("seen_steps", "steps the prey is seen", "seen: grows"),
                                ("seen_close_steps", "steps the prey is seen close", "seen close: grows"),
                                ("longest_seen_run", "the longest run of sightings", "seen consecutively: grows")):  # fmt: skip
        shares = predators.assign(share=predators[column] / predators.steps)
        verdicts.append(_difference(task, f"{what}, as a share of the epoch, grow", paper, _slope(per_seed(shares, "share")),
                                    True, "per epoch", f"slope of {what} over the epoch's steps"))  # fmt: skip
    pred_eval = evaluation[evaluation.role == "predator"] if "role" in evaluation else evaluation
    learned, random = pred_eval[pred_eval.policy == "learned"], pred_eval[pred_eval.policy == "random"]
    if learned.empty or random.empty:
        verdicts.append(Verdict(task, "the predator learns to follow the prey", "follows the prey", "no evaluation", NOT_COMPARABLE))
        return verdicts
    follow = (learned.longest_seen_run / learned.steps).groupby(learned.seed).mean()
    baseline = float((random.longest_seen_run / random.steps).mean())
    verdicts.append(_difference(task, "the predator learns to follow the prey", "follows the prey", follow.to_numpy(dtype=float) - baseline,
                                True, "", "greedy predator's longest run of sightings as a share of the episode, less the random policy's"))  # fmt: skip
    return verdicts


CHECKS = {"obstacle_avoidance": obstacle_avoidance, "foraging": foraging, "predator_prey": predator_prey}


def verdicts(task: str, metrics: pd.DataFrame, evaluation: pd.DataFrame) -> list[Verdict]:
    """The paper's claims about ``task`` checked on the metrics and greedy evaluation of one protocol."""
    return CHECKS[task](metrics, evaluation)


def verdict_table(found: list[Verdict]) -> pd.DataFrame:
    return pd.DataFrame([v.row() for v in found], columns=["task", "claim", "paper", "ours", "verdict", "basis"])
