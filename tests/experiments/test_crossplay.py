"""Cross-play of co-training snapshots: the pairings, their determinism, a fair pool for every
side, the verdict on the schedules, and the command."""

import pandas as pd
import pytest
from click.testing import CliRunner

from marl_robobo.cli import main
from marl_robobo.experiments.crossplay import SCRIPTED_PREY, crossplay, strength_verdict, strengths
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.training import train


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cotraining")
    paths = []
    for name in ("predator_prey_cotrain", "predator_prey_alternating"):
        for seed in (0, 1):
            path = folder / f"{name}__seed{seed}"
            train(load_protocol(name).scaled(epochs=4, steps=30), seed, path, progress=False)
            paths.append(str(path))
    return paths


def test_every_pairing_is_played(runs):
    table = crossplay(runs, episodes=2, steps=40, workers=1, progress=False)
    pairings = table.drop_duplicates(["run", "kind", "predator", "prey", "opponent_run"]).groupby(["run", "kind"]).size()
    for run in runs:
        assert pairings[run, "within"] == 2 * 2  # snapshots after epochs 2 and 4, each side against each
        assert pairings[run, "fixed prey"] == len(SCRIPTED_PREY) + 1  # the scripts and a random prey
        assert pairings[run, "fixed predator"] == 2  # random and Braitenberg
        assert pairings[run, "across"] == len(runs) - 1
    assert (table.groupby(["run", "kind", "predator", "prey", "opponent_run"]).size() == 2).all()
    assert set(table.captured) <= {0.0, 1.0} and table[table.captured == 1].time_to_capture.notna().all()
    assert set(table.schedule) == {"simultaneous", "alternating"}


def test_the_same_seed_plays_the_same_episodes(runs):
    a = crossplay(runs[:2], episodes=2, steps=40, seed=7, workers=1, progress=False)
    b = crossplay(runs[:2], episodes=2, steps=40, seed=7, workers=2, progress=False)
    pd.testing.assert_frame_equal(a, b)


def test_every_side_is_judged_on_the_same_pool(runs):
    strength = strengths(crossplay(runs, episodes=2, steps=40, workers=1, progress=False))
    assert strength.predator_episodes.nunique() == 1 and strength.prey_episodes.nunique() == 1
    assert strength.predator_episodes.iloc[0] == 2 * (len(SCRIPTED_PREY) + 1 + len(runs))
    assert strength.prey_episodes.iloc[0] == 2 * (2 + len(runs))


def test_an_interrupted_crossplay_plays_again_only_the_pairings_it_had_not_kept(runs, tmp_path):
    keep = tmp_path / "pairings"
    whole = crossplay(runs[:2], episodes=2, steps=40, workers=1, progress=False, keep=keep)
    pd.testing.assert_frame_equal(whole, crossplay(runs[:2], episodes=2, steps=40, workers=1, progress=False))
    files = sorted(keep.iterdir())
    assert len(files) == 2 * (2 * 2 + len(SCRIPTED_PREY) + 1 + 2 + 1) and not list(keep.glob(".*"))
    for lost in files[:5]:  # as a kill leaves it: those not yet played are not there
        lost.unlink()
    marked = files[5]  # a kept pairing is read, not played again
    pd.read_csv(marked).assign(captured=0.25).to_csv(marked, index=False)
    again = crossplay(runs[:2], episodes=2, steps=40, workers=1, progress=False, keep=keep)
    assert sorted(keep.iterdir()) == files
    changed = again.captured != whole.captured
    assert changed.sum() == 2 and (again.captured[changed] == 0.25).all()
    pd.testing.assert_frame_equal(again[~changed], whole[~changed])
    crossplay(runs[:2], episodes=2, steps=40, seed=8, workers=1, progress=False, keep=keep)
    assert len(list(keep.iterdir())) == 2 * len(files)  # other settings, other pairings


@pytest.mark.parametrize("backend", ["dask", "ray"])
def test_on_a_cluster_the_pairings_are_played_as_locally(runs, tmp_path, backend):
    pytest.importorskip({"dask": "dask.distributed", "ray": "ray"}[backend])
    local = crossplay(runs[:2], episodes=1, steps=30, workers=1, progress=False)
    played = crossplay(runs[:2], episodes=1, steps=30, workers=2, progress=False, keep=tmp_path / "kept", backend=backend)
    pd.testing.assert_frame_equal(local, played)
    assert len(list((tmp_path / "kept").iterdir())) == 2 * (2 * 2 + len(SCRIPTED_PREY) + 1 + 2 + 1)


def test_the_verdict_names_a_schedule_only_when_the_interval_excludes_zero():
    def table(simultaneous, alternating):
        rows = [{"run": f"s{i}", "protocol": "c", "schedule": "simultaneous", "seed": i, "predator_capture_rate": v,
                 "prey_escape_rate": 0.5} for i, v in enumerate(simultaneous)]  # fmt: skip
        rows += [{"run": f"a{i}", "protocol": "a", "schedule": "alternating", "seed": i, "predator_capture_rate": v,
                  "prey_escape_rate": 0.5} for i, v in enumerate(alternating)]  # fmt: skip
        return pd.DataFrame(rows)

    clear = {v["side"]: v["verdict"] for v in strength_verdict(table([0.9, 0.95, 0.92, 0.97], [0.3, 0.35, 0.32, 0.4]))}
    assert clear["predator"] == "simultaneous gives the stronger predator"
    assert clear["prey"].startswith("no clear difference")
    mixed = {v["side"]: v["verdict"] for v in strength_verdict(table([0.9, 0.2, 0.6, 0.4], [0.3, 0.8, 0.5, 0.6]))}
    assert mixed["predator"].startswith("no clear difference")


def test_the_command_writes_its_report_and_refuses_what_is_not_cotraining(runs, tmp_path):
    out = tmp_path / "cp"
    result = CliRunner().invoke(main, ["crossplay", *runs, "--episodes", "1", "--steps", "30", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} == {"crossplay.csv", "strengths.csv", "crossplay.md", "crossplay_grids.png",
                                                "arms_race.png", "fixed_opponents.png", "pairings"}  # fmt: skip
    first = (out / "crossplay.csv").read_bytes()
    pairings = len(list((out / "pairings").iterdir()))
    assert pairings == len(runs) * (2 * 2 + len(SCRIPTED_PREY) + 1 + 2 + len(runs) - 1)
    result = CliRunner().invoke(main, ["crossplay", *runs, "--episodes", "1", "--steps", "30", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"{pairings} of {pairings} pairings already played" in result.output
    assert (out / "crossplay.csv").read_bytes() == first
    report = (out / "crossplay.md").read_text()
    assert "## Which schedule gives the stronger side" in report
    assert "gives the stronger" in report or "no clear difference" in report
    chase = tmp_path / "chase"
    train(load_protocol("predator_prey").scaled(epochs=1, steps=10), 0, chase, progress=False)
    result = CliRunner().invoke(main, ["crossplay", str(chase), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "its prey does not learn" in result.output
    result = CliRunner().invoke(main, ["crossplay", str(tmp_path), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "not a run folder" in result.output
    two = tmp_path / "two_against_two"
    train(load_protocol("predator_prey_2v2_cotrain").scaled(epochs=2, steps=10), 0, two, progress=False)
    result = CliRunner().invoke(main, ["crossplay", runs[0], str(two), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "these runs play on several: predator_prey_learning" in result.output
    assert not (tmp_path / "x").exists()


def test_with_two_prey_a_capture_is_the_share_caught_and_its_time_is_until_the_last(tmp_path):
    from marl_robobo.experiments.evaluation import evaluate_chase
    from marl_robobo.experiments.runs import load_tables

    protocol = load_protocol("predator_prey_2v2_cotrain").scaled(epochs=2, steps=30)
    paths = [str(tmp_path / f"seed{seed}") for seed in (0, 1)]
    for seed, path in enumerate(paths):
        train(protocol, seed, path, progress=False)
    table = crossplay(paths, episodes=4, steps=150, workers=1, progress=False)
    assert set(table.captured) <= {0.0, 0.5, 1.0} and 0.5 in set(table.captured)
    assert (table.time_to_capture.notna() == (table.captured == 1.0)).all()
    # Braitenberg predators against the first run's final prey, as evaluate_chase plays them.
    played = table[(table.run == paths[0]) & (table.predator == "braitenberg")].sort_values("episode")
    prey = {"prey_0": load_tables(paths[0])["prey_0"]}
    chase = evaluate_chase(prey, "predator_prey_2v2", 4, 150, 2000, dict(protocol.env), "braitenberg")
    first = chase[chase.agent == "predator_0"]
    assert played.captured.tolist() == (first.prey_captured / 2).tolist()
    assert played.time_to_capture.fillna(-1).tolist() == first.steps.where(first.prey_captured == 2, -1).tolist()
