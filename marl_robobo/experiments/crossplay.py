"""Co-training as a game: predators and prey from every checkpoint of co-training, played
against each other and against fixed opponents.

A co-training run keeps both sides' tables every few epochs (``[cotraining] snapshot_every``,
in ``snapshots/epoch<k>/``). For each run, :func:`crossplay` plays

- ``within``: the predator of every snapshot against the prey of every snapshot of the same run
  (the arms race: does a later prey escape an earlier predator, a later predator catch it?);
- ``fixed prey``: the run's final predator against scripted prey (the wanderer at each level,
  the evasive prey) and a random one;
- ``fixed predator``: the run's final prey against a random and a Braitenberg predator;
- ``across``: every run's final predator against every run's final prey, whatever the
  schedule that trained each;

every pairing over the same greedy episodes (the same episode seeds), on the protocol's
evaluation arena with its env options. A side's **strength** is then judged on a pool every
run's side meets alike: a predator's, its capture rate against the fixed prey and every run's
final prey; a prey's, the share of episodes it escapes against the fixed predators and every
run's final predator. With several prey (``predator_prey_2v2_cotrain``), an episode's capture
is the share of the prey caught (a scripted one too), and its time to capture the steps until
the last is caught: the predators score as a team, the prey as one. :func:`strength_verdict`
compares the schedules (simultaneous, alternating) with the IQM over runs and a bootstrap
interval of the difference.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pandas as pd

from marl_robobo.analysis.stats import bootstrap, bootstrap_difference, seeds_phrase
from marl_robobo.experiments.engine import run_jobs
from marl_robobo.experiments.runs import RunDirectory, kept_path, kept_table, load_tables, run_digest, say_kept
from marl_robobo.learning import QTable
from marl_robobo.sim import load_scenario

#: Scripted prey the final predators meet: the wanderer at every level, and the evasive prey.
SCRIPTED_PREY = (*(("wanderer", level) for level in range(1, 6)), ("evasive", 3))


def cotraining_run(run_dir: str | Path) -> dict:
    """What cross-play needs of a finished co-training run: its protocol's settings and its
    snapshots (``{epoch: {agent: table}}``)."""
    run = RunDirectory(run_dir)
    if not run.config.is_file():
        raise FileNotFoundError(f"{run.path}: not a run folder of `marl-robobo train` (no config.json)")
    config = json.loads(run.config.read_text())
    protocol = config["protocol"]
    if protocol["task"] != "predator_prey":
        raise ValueError(f"{run.path}: a run of {protocol['task']}; cross-play needs co-training runs of predator-prey")
    final = load_tables(run.path)
    if not any(name.startswith("prey") for name in final):
        raise ValueError(f"{run.path}: its prey does not learn ({protocol['name']} is not co-training)")
    snapshots = {}
    for folder in sorted((run.path / "snapshots").glob("epoch*")):
        snapshots[int(folder.name.removeprefix("epoch"))] = {p.stem.removeprefix("q_table_"): QTable.load(p) for p in sorted(folder.glob("q_table_*.json"))}
    if not snapshots:
        raise FileNotFoundError(f"{run.path}: no snapshots/; train a protocol with [cotraining] snapshot_every (or is the run unfinished?)")
    return {
        "path": str(run.path), "protocol": protocol["name"], "schedule": protocol["cotraining"]["schedule"], "seed": config["seed"],
        "env": dict(protocol.get("env", {})), "scenario": protocol["evaluation"]["scenarios"][0],
        "steps": int(protocol["evaluation"]["steps"]), "snapshots": snapshots, "final": max(snapshots),
    }  # fmt: skip


def _scripted_arena(scenario: str, controller: str, level: int):
    """The arena with its prey driven by a script instead of a table."""
    arena = load_scenario(scenario)
    robots = tuple(dataclasses.replace(r, controller=controller, difficulty=level) if r.role == "prey" else r for r in arena.robots)
    return dataclasses.replace(arena, robots=robots, name=f"{arena.name} ({controller} {level})")


def play(predator: dict | None, prey: dict | None, arena, env: dict, episodes: int, steps: int, seed: int, policy: str = "learned") -> pd.DataFrame:
    """Greedy episodes of one pairing: ``predator`` and ``prey`` are ``{agent: table}`` (None:
    the side is driven by ``policy``, or by the arena's script, or at random). One row per
    episode: ``captured``, the share of the arena's prey caught (with one prey, 0 or 1), and
    ``time_to_capture``, the steps until the last of them was caught (NaN: one was not)."""
    from marl_robobo.experiments.evaluation import evaluate_chase
    from marl_robobo.experiments.measures import chase_outcomes

    tables = {**(predator or {}), **(prey or {})}
    return chase_outcomes(evaluate_chase(tables, arena, episodes, steps, seed, env, "learned" if predator else policy), ["episode"])


def _job(kind: str, run: str, opponent_run: str, predator_label: str, prey_label: str, predator, prey, arena, env, episodes, steps,
         seed, policy, kept: Path | None = None) -> pd.DataFrame:  # fmt: skip
    def rows():
        played = play(predator, prey, arena, env, episodes, steps, seed, policy)
        return played.assign(kind=kind, run=run, opponent_run=opponent_run, predator=predator_label, prey=prey_label)

    # read back as written: an empty opponent_run stays "", a missing time to capture NaN
    return kept_table(kept, rows, keep_default_na=False, na_values={"time_to_capture": [""]})


def kept_file(job: tuple, keep: str | Path, digests: dict) -> Path:
    """Where :func:`crossplay` keeps the rows of one pairing (a job of :func:`_job`) in the
    folder ``keep``: a name from its run and kind, and a digest of both runs' config, tables
    and snapshots and the library's version and code, the arena and every setting. ``digests``
    holds what is made once for many pairings, filled as needed: each run's digest, by its
    path, and each arena's text, by ``("arena", name)`` (a key no run's path can be)."""
    kind, run, opponent_run, predator_label, prey_label, _, _, arena, env, episodes, steps, seed, policy = job
    for path in filter(None, (run, opponent_run)):
        if path not in digests:
            digests[path] = run_digest(path, snapshots=True).hexdigest()
    if isinstance(arena, str):
        if ("arena", arena) not in digests:
            digests["arena", arena] = repr(load_scenario(arena))
        arena = digests["arena", arena]
    settings = [kind, predator_label, prey_label, arena if isinstance(arena, str) else repr(arena), env, episodes, steps, seed, policy]
    return kept_path(keep, f"{Path(run).name}-{kind.replace(' ', '_')}", [digests[run], digests.get(opponent_run, "")], settings)


def _side(tables: dict, role: str) -> dict:
    return {name: table for name, table in tables.items() if name.startswith(role)}


def crossplay(run_dirs: list[str | Path], episodes: int = 20, steps: int | None = None, seed: int = 2000,
              workers: int | None = None, progress: bool = True, keep: str | Path | None = None, backend: str = "local",
              address: str | None = None) -> pd.DataFrame:  # fmt: skip
    """Every pairing of the module docstring, one row per episode: ``kind``, the predator's and
    the prey's labels (``epoch 4``, ``wanderer 5``, ``random``, ``braitenberg``), the run and
    the opponent's run, ``captured`` (the share of the prey caught: with one prey, 0 or 1) and
    ``time_to_capture`` (steps until the last was caught; NaN: one was not).

    With ``keep``, each pairing's rows are kept in that folder as it is played, and taken from
    it when the same pairing is asked for again (see :func:`kept_file`): an interrupted
    cross-play, run again, plays only what it had not (with ``progress``, how many pairings are
    taken is said on stderr). ``backend`` and ``address`` run the pairings on a cluster, as
    :func:`~marl_robobo.experiments.engine.run_jobs` takes them."""
    infos = [cotraining_run(d) for d in run_dirs]
    arenas: dict[str, list[str]] = {}
    for info in infos:
        arenas.setdefault(info["scenario"], []).append(info["path"])
    if len(arenas) > 1:  # every side must meet the same pool, in the same game
        each = "; ".join(f"{arena} ({', '.join(paths)})" for arena, paths in arenas.items())
        raise ValueError(f"cross-play sets every run's sides against each other on one arena, and these runs play on several: "
                         f"{each} (play each arena's runs apart)")  # fmt: skip
    jobs = []
    for info in infos:
        run, env, arena = info["path"], info["env"], info["scenario"]
        budget = steps or info["steps"]
        snaps, final = info["snapshots"], info["snapshots"][info["final"]]
        for e_pred, pred_tables in snaps.items():
            for e_prey, prey_tables in snaps.items():
                jobs.append(("within", run, run, f"epoch {e_pred}", f"epoch {e_prey}", _side(pred_tables, "predator"),
                             _side(prey_tables, "prey"), arena, env, episodes, budget, seed, "learned"))  # fmt: skip
        for controller, level in SCRIPTED_PREY:
            jobs.append(("fixed prey", run, "", f"epoch {info['final']}", f"{controller} {level}", _side(final, "predator"), None,
                         _scripted_arena(arena, controller, level), env, episodes, budget, seed, "learned"))  # fmt: skip
        jobs.append(("fixed prey", run, "", f"epoch {info['final']}", "random", _side(final, "predator"), None, arena, env,
                     episodes, budget, seed, "learned"))  # fmt: skip
        for policy in ("random", "braitenberg"):
            jobs.append(("fixed predator", run, "", policy, f"epoch {info['final']}", None, _side(final, "prey"), arena, env,
                         episodes, budget, seed, policy))  # fmt: skip
        for other in infos:
            if other["path"] != run:
                jobs.append(("across", run, other["path"], f"epoch {info['final']}", f"epoch {other['final']}",
                             _side(final, "predator"), _side(other["snapshots"][other["final"]], "prey"), arena, env, episodes,
                             budget, seed, "learned"))  # fmt: skip
    if keep is not None:
        Path(keep).mkdir(parents=True, exist_ok=True)
        digests: dict[str, str] = {}
        jobs = [(*job, kept_file(job, keep, digests)) for job in jobs]
        kept = sum(job[-1].is_file() for job in jobs)
        if progress:
            say_kept(kept, len(jobs), "pairings", "played", keep)
    frames = run_jobs(_job, jobs, workers, backend, address, progress=progress, desc="cross-play", unit="pairing")
    table = pd.concat(frames, ignore_index=True)
    meta = pd.DataFrame([{"run": i["path"], "protocol": i["protocol"], "schedule": i["schedule"], "seed": i["seed"]} for i in infos])
    table = table.merge(meta, on="run", how="left")
    return table[["protocol", "schedule", "seed", "run", "kind", "predator", "prey", "opponent_run", "episode", "captured",
                  "time_to_capture", "steps"]]  # fmt: skip


def capture_grid(table: pd.DataFrame, value: str = "captured") -> dict[str, pd.DataFrame]:
    """Per protocol, the ``within`` pairings as a grid: predator snapshot (rows) by prey
    snapshot (columns), the mean over its runs' episodes of ``value`` (capture rate, or the
    median time to capture with an episode without one counted at its budget)."""
    within = table[table.kind == "within"].assign(
        predator_epoch=lambda t: t.predator.str.removeprefix("epoch ").astype(int),
        prey_epoch=lambda t: t.prey.str.removeprefix("epoch ").astype(int),
        time_to_capture=lambda t: t.time_to_capture.fillna(t.steps),
    )
    how = "median" if value == "time_to_capture" else "mean"
    return {protocol: rows.pivot_table(index="predator_epoch", columns="prey_epoch", values=value, aggfunc=how)
            for protocol, rows in within.groupby("protocol")}  # fmt: skip


def strengths(table: pd.DataFrame) -> pd.DataFrame:
    """Per run, each side's strength against the pool every run's side meets alike: the final
    predator's capture rate against the fixed prey and every run's final prey (its own
    included), and the final prey's escape rate against the fixed predators and every run's
    final predator."""
    within = table[table.kind == "within"]
    final = within.predator.str.removeprefix("epoch ").astype(int).groupby(within.run).max()
    label = {run: f"epoch {e}" for run, e in final.items()}
    own = table[(table.kind == "within") & (table.predator == table.run.map(label)) & (table.prey == table.run.map(label))]
    own = own.assign(opponent_run=own.run)
    rows = []
    for run, meta in table.groupby("run").first().iterrows():
        as_predator = pd.concat([table[(table.run == run) & (table.kind.isin(["fixed prey", "across"]))], own[own.run == run]])
        # A prey meets the predators of the other runs in their "across" rows, and its own.
        as_prey = pd.concat([table[(table.run == run) & (table.kind == "fixed predator")],
                             table[(table.kind == "across") & (table.opponent_run == run)], own[own.run == run]])  # fmt: skip
        rows.append({"run": run, "protocol": meta.protocol, "schedule": meta.schedule, "seed": meta.seed,
                     "predator_capture_rate": as_predator.captured.mean(), "prey_escape_rate": 1.0 - as_prey.captured.mean(),
                     "predator_episodes": len(as_predator), "prey_episodes": len(as_prey)})  # fmt: skip
    return pd.DataFrame(rows)


def strength_verdict(strength: pd.DataFrame) -> list[dict]:
    """For each side, which co-training schedule gives the stronger one: the IQM over runs of
    each schedule with its interval, and the interval of their difference."""
    verdicts = []
    schedules = sorted(strength.schedule.unique())
    for side, column in (("predator", "predator_capture_rate"), ("prey", "prey_escape_rate")):
        by = {s: strength[strength.schedule == s][column].to_numpy(dtype=float) for s in schedules}
        summary = {s: bootstrap(v) for s, v in by.items()}
        row = {"side": side, "measure": column.replace("_", " "), **{s: summary[s].format(2) for s in schedules}}
        if len(schedules) == 2:
            a, b = schedules
            difference = bootstrap_difference(by[a], by[b])
            if difference.excludes_zero:
                verdict = f"{a if difference.value > 0 else b} gives the stronger {side}"
            else:
                verdict = f"no clear difference (the interval of {a} less {b} includes 0)"
            row |= {"difference": f"{a} less {b}: {difference.format(2)}", "verdict": verdict}
        else:
            row |= {"difference": "", "verdict": f"one schedule only ({', '.join(schedules)}): nothing to compare"}
        row["runs"] = ", ".join(f"{s}: {seeds_phrase(len(v))}" for s, v in by.items())
        verdicts.append(row)
    return verdicts


def write_report(table: pd.DataFrame, out: Path, figures: list[Path]) -> Path:
    """``crossplay.md``: the verdict on the schedules, the strengths per run and the figures."""
    strength = strengths(table)
    verdicts = pd.DataFrame(strength_verdict(strength))
    episodes = int(table.groupby(["run", "kind", "predator", "prey", "opponent_run"]).size().min())
    lines = [
        "# Cross-play of co-training\n",
        f"Made by `marl-robobo crossplay`: {strength.run.nunique()} runs, {episodes} greedy episodes per pairing, the same "
        "episode seeds in every pairing. A predator's strength is its capture rate against the scripted prey (the "
        "wanderer at levels 1-5, the evasive prey), a random prey and every run's final prey; a prey's is the share of "
        "episodes it escapes against a random and a Braitenberg predator and every run's final predator (with several "
        "prey, an episode's capture is the share of them caught, a scripted one too, and its time to capture the steps "
        "until the last is caught). IQM over runs, 95 % bootstrap intervals in brackets.\n",
        "## Which schedule gives the stronger side\n",
        verdicts.to_markdown(index=False) + "\n",
        "## Per run\n",
        strength.drop(columns=["run"]).round(3).to_markdown(index=False) + "\n",
        "## Against fixed opponents (capture rate, mean over runs)\n",
        table[table.kind.str.startswith("fixed")].groupby(["protocol", "kind", "predator", "prey"]).captured.mean().unstack("protocol")
        .round(2).to_markdown() + "\n",  # fmt: skip
        "Figures: " + ", ".join(f"[{p.stem}]({p.name})" for p in figures) + "\n",
    ]
    report = out / "crossplay.md"
    report.write_text("\n".join(lines))
    return report
