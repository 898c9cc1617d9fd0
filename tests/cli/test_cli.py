"""The marl-robobo command, run for real on tiny budgets."""

import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from marl_robobo.cli import main


def test_scenarios_lists_the_builtins():
    result = CliRunner().invoke(main, ["scenarios"])
    assert result.exit_code == 0 and "oa_maze" in result.output and "foraging" in result.output
    assert "protocols" in result.output and "predator_prey_alternating" in result.output
    profiles = result.output.split("reality profiles")[1]
    assert "robobo_hardware" in profiles and "stress" in profiles and "sample-and-hold" in profiles  # with its description


def test_scenarios_shows_a_built_in_file_to_start_from(tmp_path):
    from marl_robobo.experiments.protocols import load_protocol
    from marl_robobo.sim.reality import load_reality
    from marl_robobo.sim.scenario import load_scenario, parse_scenario

    result = CliRunner().invoke(main, ["scenarios", "--show", "robobo_hardware"])
    assert result.exit_code == 0, result.output
    mine = tmp_path / "my_robot.toml"
    mine.write_text(result.output.replace("left_gain = 0.95", "left_gain = 0.9"))  # a user's robot, edited from it
    assert load_reality(mine).values() == {**load_reality("robobo_hardware").values(), "actuation.left_gain": 0.9}
    shown = CliRunner().invoke(main, ["scenarios", "--show", "protocol:foraging"])
    path = tmp_path / "foraging.toml"
    path.write_text(shown.output)
    assert shown.exit_code == 0 and load_protocol(path) == load_protocol("foraging")
    assert parse_scenario(CliRunner().invoke(main, ["scenarios", "--show", "scenario:foraging"]).output) == load_scenario("foraging")
    for spec, error in [("foraging", "'foraging' is a built-in scenario and a protocol: give scenario:foraging or protocol:foraging"),
                        ("atlantis", "no built-in scenario, protocol or profile named 'atlantis'"),
                        ("profile:oa_maze", "no built-in profile named 'oa_maze'"),
                        ("planet:oa_maze", "expected KIND:NAME with KIND one of scenario, protocol, profile")]:  # fmt: skip
        result = CliRunner().invoke(main, ["scenarios", "--show", spec])
        assert result.exit_code == 2 and error in result.output, result.output


def test_every_command_shows_its_help():
    for command in [None, *main.commands]:
        result = CliRunner().invoke(main, [command, "--help"] if command else ["--help"])
        assert result.exit_code == 0, (command, result.output)
        assert "Usage:" in result.output and "Error" not in result.output


def test_rollout_writes_a_gif(tmp_path):
    out = tmp_path / "roll.gif"
    result = CliRunner().invoke(main, ["rollout", "predator_prey", "--steps", "5", "--size", "120", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert iio.imread(out).shape[0] == 6  # the start and five steps


def test_rollout_names_a_bad_scenario():
    result = CliRunner().invoke(main, ["rollout", "atlantis"])
    assert result.exit_code == 2 and "no built-in scenario named 'atlantis'" in result.output


def test_rollout_under_a_profile_drives_and_shows_the_profiles_robot(tmp_path):
    """Under robobo_hardware the wanderer reads the hardware curve's readings in simulated
    units, as the environments' scripted robots do: raw, a sensor's idle floor (up to about 50)
    is over its threshold of 20, and it would spin on the spot for ever."""

    def robot_at(frame):  # the black robot's centre in the top-down view (pixels)
        ys, xs = np.nonzero(frame[:, :120, :3].max(axis=2) < 50)
        return np.array([xs.mean(), ys.mean()])

    videos = {}
    for profile in ("nominal", "robobo_hardware"):
        out = tmp_path / f"{profile}.gif"
        args = ["rollout", "oa_walls", "--steps", "40", "--size", "120", "--profile", profile, "--out", str(out)]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
        assert result.output.rstrip().endswith("under robobo_hardware)") == (profile == "robobo_hardware")
        videos[profile] = iio.imread(out)
    hardware = videos["robobo_hardware"]
    assert np.linalg.norm(robot_at(hardware[-1]) - robot_at(hardware[0])) > 20  # it drove off (0.96 m; raw readings: 8 mm)
    assert not np.array_equal(hardware[1:], videos["nominal"][1:])
    result = CliRunner().invoke(main, ["rollout", "oa_walls", "--profile", "moon"])
    assert result.exit_code == 2 and "--profile: no built-in reality profile named 'moon'" in result.output


def test_builtin_scenarios_load_from_an_installed_package(tmp_path):
    # Run outside the checkout, so that the installed package (not the source tree) is imported.
    code = "from marl_robobo.sim import builtin_scenarios, load_scenario; print(len([load_scenario(n) for n in builtin_scenarios()]))"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert int(out.stdout) >= 5


def test_train_evaluate_and_render_on_a_tiny_budget(tmp_path):
    runner = CliRunner()
    result = runner.invoke(main, ["train", "foraging", "--seeds", "2", "--epochs", "2", "--steps", "20", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    table = tmp_path / "foraging__seed1" / "q_table.json"
    assert table.exists() and (tmp_path / "foraging__evaluation.csv").exists()
    assert "braitenberg" in result.output and "random" in result.output

    out = tmp_path / "eval.csv"
    result = runner.invoke(main, ["evaluate", "foraging", "--table", str(table), "--scenario", "foraging",
                                  "--episodes", "2", "--steps", "15", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert out.read_text().count("\n") == 3  # a header and two episodes

    gif = tmp_path / "agent.gif"
    result = runner.invoke(main, ["render", "foraging", "--table", str(table), "--scenario", "foraging",
                                  "--steps", "4", "--size", "120", "--out", str(gif)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert iio.imread(gif).shape[0] == 5


def test_evaluate_refuses_a_table_of_another_task(tmp_path):
    runner = CliRunner()
    runner.invoke(main, ["train", "foraging", "--epochs", "1", "--steps", "5", "--out", str(tmp_path), "--no-evaluate"])
    table = tmp_path / "foraging__seed0" / "q_table.json"
    result = runner.invoke(main, ["evaluate", "obstacle_avoidance", "--table", str(table), "--scenario", "oa_walls"])
    assert result.exit_code == 2 and "does not fit" in result.output


def test_evaluate_a_dithering_table(tmp_path):
    runner = CliRunner()
    runner.invoke(main, ["train", "obstacle_avoidance", "--epochs", "1", "--steps", "5", "--out", str(tmp_path), "--no-evaluate"])
    table = str(tmp_path / "obstacle_avoidance__seed0")
    frames = {}
    for epsilon in ("0", "0.5"):
        out = tmp_path / f"eps{epsilon}.csv"
        result = runner.invoke(main, ["evaluate", "obstacle_avoidance", "--table", table, "--scenario", "oa_walls", "--episodes", "2",
                                      "--steps", "100", "--epsilon", epsilon, "--out", str(out)])  # fmt: skip
        assert result.exit_code == 0, result.output
        frames[epsilon] = pd.read_csv(out)
    assert set(frames["0"].policy) == {"learned"} and set(frames["0.5"].policy) == {"learned_eps0.5"}
    assert not frames["0"].coverage.equals(frames["0.5"].coverage)  # other actions, another path
    for task, args, hint in (("obstacle_avoidance", ["--epsilon", "1.5"], "--epsilon"),
                             ("obstacle_avoidance", ["--epsilon", "0.1", "--policy", "random"], "--policy random drives as it is"),
                             ("predator_prey", ["--epsilon", "0.1", "--policy", "random"], "--policy random drives as it is"),
                             ("predator_prey", ["--epsilon", "0.1"], "predator-prey tables are evaluated greedily")):  # fmt: skip
        result = runner.invoke(main, ["evaluate", task, "--scenario", "oa_walls", "--episodes", "1", *args]
                               + (["--table", table] if "random" not in args else []))  # fmt: skip
        assert result.exit_code == 2 and hint in result.output, result.output


def test_evaluate_a_baseline_on_a_map_never_trained_on():
    result = CliRunner().invoke(main, ["evaluate", "obstacle_avoidance", "--policy", "braitenberg", "--scenario", "oa_rooms",
                                       "--episodes", "1", "--steps", "20"])  # fmt: skip
    assert result.exit_code == 0 and "oa_rooms" in result.output


def test_the_chase_has_a_braitenberg_baseline_that_beats_random(tmp_path):
    from marl_robobo.experiments.evaluation import evaluate_chase

    rates = {}
    for policy in ("random", "braitenberg"):
        table = evaluate_chase({}, "predator_prey", 10, 500, 1000, {}, policy)
        rates[policy] = (table[table.role == "predator"].prey_captured > 0).mean()
    assert rates["braitenberg"] >= 0.8 and rates["braitenberg"] > rates["random"], rates
    runner = CliRunner()
    result = runner.invoke(main, ["evaluate", "predator_prey", "--policy", "braitenberg", "--scenario", "predator_prey",
                                  "--episodes", "1", "--steps", "40"])  # fmt: skip
    assert result.exit_code == 0 and "braitenberg" in result.output
    gif = tmp_path / "chase.gif"
    result = runner.invoke(main, ["render", "predator_prey", "--policy", "braitenberg", "--scenario", "predator_prey",
                                  "--steps", "5", "--size", "96", "--out", str(gif)])  # fmt: skip
    assert result.exit_code == 0 and gif.stat().st_size > 1000


def test_a_chase_evaluation_scores_the_predators_as_a_team(tmp_path):
    out = tmp_path / "chase.csv"
    result = CliRunner().invoke(main, ["evaluate", "predator_prey", "--policy", "braitenberg", "--scenario", "predator_prey_2v2",
                                       "--episodes", "6", "--steps", "40", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "the predators as a team" in result.output
    predators = pd.read_csv(out).query("role == 'predator'").groupby("episode")
    caught, length = predators.prey_captured.max(), predators.steps.max()  # their episode ends at the last capture
    team = [line for line in result.output.splitlines() if line.startswith("predator_prey_2v2 braitenberg")][-1]
    assert [float(v) for v in team.split()[2:]] == pytest.approx([caught.mean() / 2, (caught == 2).mean(), length.median(), 6], abs=1e-3)
    assert 0 < (caught == 2).mean() < caught.mean() / 2  # at 40 steps some episodes leave a prey free (seed 0)


@pytest.mark.parametrize("backend", ["dask", "ray"])
def test_train_on_a_cluster_gives_the_local_runs(tmp_path, backend):
    pytest.importorskip({"dask": "dask.distributed", "ray": "ray"}[backend])
    runner = CliRunner()
    for where in ("local", backend):
        args = ["train", "foraging", "--seeds", "2", "--epochs", "1", "--steps", "40", "--no-evaluate", "--workers", "2",
                "--backend", where, "--out", str(tmp_path / where)]  # fmt: skip
        result = runner.invoke(main, args)
        assert result.exit_code == 0, result.output
    for seed in (0, 1):
        for name in ("q_table.json", "metrics.csv", "checkpoint.json"):
            local, there = (tmp_path / where / f"foraging__seed{seed}" / name for where in ("local", backend))
            assert local.read_bytes() == there.read_bytes(), (seed, name)


def test_the_readme_python_examples_run():
    # Every ```python block of the README, as a user would paste it.
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) >= 3
    for block in blocks:
        namespace: dict = {}
        exec(compile(block, "README", "exec"), namespace)


# what each command of the README's CLI block gets on top, to run on a tiny budget
TINY = {"train": ["--epochs", "1", "--steps", "10", "--no-evaluate"], "evaluate": ["--episodes", "1", "--steps", "10"],
        "render": ["--steps", "3", "--size", "120"], "rollout": ["--size", "120"], "scenarios": [],
        "sweep": ["--epochs", "1", "--steps", "10", "--episodes", "1", "--evaluate", "oa_walls"],
        "transfer": ["--episodes", "1", "--steps", "10"], "crossplay": ["--episodes", "1", "--steps", "10", "--workers", "1"]}  # fmt: skip


def test_the_readme_cli_block_runs_in_order(tmp_path, monkeypatch):
    import glob
    import re
    import shlex
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = next(b for b in re.findall(r"```bash\n(.*?)```", readme, re.S) if "marl-robobo train" in b)
    monkeypatch.chdir(tmp_path)
    commands = [shlex.split(line.split("#")[0]) for line in block.splitlines() if line.startswith("marl-robobo")]
    assert len(commands) >= 8
    for argv in commands:
        args = [expanded for arg in argv[1:] for expanded in (sorted(glob.glob(arg)) if "*" in arg else [arg])]
        result = CliRunner().invoke(main, [*args, *TINY[args[0]]])
        assert result.exit_code == 0, f"{' '.join(argv)}:\n{result.output}"


def test_a_table_is_evaluated_in_the_world_it_was_trained_in(tmp_path):
    import pandas as pd

    from marl_robobo.experiments.evaluation import evaluate
    from marl_robobo.experiments.policies import TablePolicy
    from marl_robobo.learning import QTable

    runner = CliRunner()
    runner.invoke(main, ["train", "obstacle_avoidance_explore", "--epochs", "1", "--steps", "40", "--out", str(tmp_path),
                         "--no-evaluate"])  # fmt: skip
    path = tmp_path / "obstacle_avoidance_explore__seed0" / "q_table.json"
    table = QTable.load(path)
    trained_env = table.metadata["env"]
    assert trained_env["reverse_speed"] == 30 and trained_env["ir_threshold"] == 8.0
    out = tmp_path / "eval.csv"
    result = runner.invoke(main, ["evaluate", "obstacle_avoidance", "--table", str(path), "--scenario", "oa_walls",
                                  "--episodes", "2", "--steps", "200", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    by_cli = pd.read_csv(out)
    same_world = evaluate(TablePolicy(table), "obstacle_avoidance", "oa_walls", 2, 200, env_options=trained_env)
    default_world = evaluate(TablePolicy(table), "obstacle_avoidance", "oa_walls", 2, 200)
    assert by_cli.cumulative_reward.tolist() == same_world.cumulative_reward.tolist()
    assert by_cli.cumulative_reward.tolist() != default_world.cumulative_reward.tolist()


def test_train_judges_each_obstacle_avoidance_run(tmp_path):
    result = CliRunner().invoke(main, ["train", "obstacle_avoidance", "--seeds", "2", "--epochs", "1", "--steps", "20",
                                       "--out", str(tmp_path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    per_run = result.output.split("learned table per run (seed):")[1]
    assert per_run.count("oa_maze") == 2  # crashes and coverage on each evaluation map
    assert " of 2 runs crash at most 2 times per 1000 steps on every map" in per_run


def test_evaluate_many_tables_on_many_maps_in_one_call(tmp_path):
    runner = CliRunner()
    for seed in (0, 1):
        runner.invoke(main, ["train", "obstacle_avoidance", "--seed", str(seed), "--epochs", "1", "--steps", "5",
                             "--out", str(tmp_path), "--no-evaluate"])  # fmt: skip
    out = tmp_path / "ev.csv"
    result = runner.invoke(main, ["evaluate", "obstacle_avoidance", "--table", str(tmp_path / "obstacle_avoidance__seed0"),
                                  "--table", str(tmp_path / "obstacle_avoidance__seed1"), "--scenario", "oa_walls",
                                  "--scenario", "oa_rooms", "--episodes", "1", "--steps", "10", "--out", str(out)])  # fmt: skip
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out)
    assert table.groupby(["table", "scenario"]).size().to_dict() == {
        (str(tmp_path / f"obstacle_avoidance__seed{s}"), m): 1 for s in (0, 1) for m in ("oa_rooms", "oa_walls")
    }


def test_a_baseline_runs_under_a_protocols_env_options(tmp_path):
    runner = CliRunner()
    common = ["evaluate", "obstacle_avoidance", "--policy", "braitenberg", "--scenario", "oa_obstacles", "--episodes", "1",
              "--steps", "150"]  # fmt: skip
    tables = {}
    for name, extra in {"protocol": ["--protocol", "obstacle_avoidance_dr"], "by hand": [
            "--env-option", "ir_threshold=16", "--env-option", "reverse_speed=30", "--env-option", "ir_priority=stronger",
            "--env-option", "progress_reward=5", "--env-option", "collision_reward=-20"], "plain": []}.items():  # fmt: skip
        result = runner.invoke(main, [*common, *extra, "--out", str(tmp_path / f"{name}.csv")])
        assert result.exit_code == 0, result.output
        tables[name] = pd.read_csv(tmp_path / f"{name}.csv").drop(columns="table")
    pd.testing.assert_frame_equal(tables["protocol"], tables["by hand"])
    assert not tables["protocol"].equals(tables["plain"])
    result = runner.invoke(main, [*common, "--protocol", "foraging"])
    assert result.exit_code == 2 and "a protocol of foraging, not obstacle_avoidance" in result.output


def test_evaluate_runs_under_a_reality_profile_given_as_an_env_option(tmp_path):
    from marl_robobo.experiments.evaluation import evaluate
    from marl_robobo.experiments.policies import BraitenbergPolicy

    common = ["evaluate", "obstacle_avoidance", "--policy", "braitenberg", "--scenario", "oa_obstacles", "--episodes", "2",
              "--steps", "150"]  # fmt: skip
    tables = {}
    for profile in ("robobo_hardware", "nominal"):
        result = CliRunner().invoke(main, [*common, "--env-option", f"reality={profile}", "--out", str(tmp_path / f"{profile}.csv")])
        assert result.exit_code == 0, result.output
        tables[profile] = pd.read_csv(tmp_path / f"{profile}.csv")
    library = evaluate(BraitenbergPolicy(), "obstacle_avoidance", "oa_obstacles", 2, 150, env_options={"reality": "robobo_hardware"})
    assert tables["robobo_hardware"].cumulative_reward.tolist() == library.cumulative_reward.tolist()
    assert tables["robobo_hardware"].cumulative_reward.tolist() != tables["nominal"].cumulative_reward.tolist()
    result = CliRunner().invoke(main, [*common, "--env-option", "reality=moon"])
    assert result.exit_code == 2 and "no built-in reality profile named 'moon'" in result.output


def test_evaluate_draws_each_episode_from_ranges_given_as_a_toml_inline_table(tmp_path):
    from marl_robobo.experiments.evaluation import evaluate
    from marl_robobo.experiments.policies import BraitenbergPolicy

    common = ["evaluate", "obstacle_avoidance", "--policy", "braitenberg", "--scenario", "oa_obstacles", "--episodes", "2",
              "--steps", "150", "--out", str(tmp_path / "ranges.csv")]  # fmt: skip
    text = "{ ir = { response = ['simulation', 'hardware'], band = [0.0, 15.0] }, actuation = { left_gain = [0.8, 1.0] } }"
    result = CliRunner().invoke(main, [*common, "--env-option", f"reality_ranges={text}"])
    assert result.exit_code == 0, result.output
    ranges = {"ir": {"response": ["simulation", "hardware"], "band": [0.0, 15.0]}, "actuation": {"left_gain": [0.8, 1.0]}}
    library = evaluate(BraitenbergPolicy(), "obstacle_avoidance", "oa_obstacles", 2, 150, env_options={"reality_ranges": ranges})
    nominal = evaluate(BraitenbergPolicy(), "obstacle_avoidance", "oa_obstacles", 2, 150)
    by_cli = pd.read_csv(tmp_path / "ranges.csv").cumulative_reward.tolist()
    assert by_cli == library.cumulative_reward.tolist() != nominal.cumulative_reward.tolist()
    for value, error in [("{ ir = ", "reality_ranges: expected a TOML inline table or array, such as { ir = { band = [0.0, 15.0] } }"),
                         ("{ ir = { band = [15.0, 0.0] } }", "env options: reality_ranges.ir.band: expected low <= high")]:  # fmt: skip
        result = CliRunner().invoke(main, [*common, "--env-option", f"reality_ranges={value}"])
        assert result.exit_code != 0 and error in result.output, result.output


def test_a_baseline_chases_a_runs_learning_prey_as_training_evaluates_it(tmp_path):
    # predator_prey_2v2_cotrain: two predators and a prey learn; its evaluation sets the
    # baseline predators against the run's prey, and `evaluate --policy P --table RUN` does too.
    runner = CliRunner()
    result = runner.invoke(main, ["train", "predator_prey_2v2_cotrain", "--epochs", "1", "--steps", "30", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    run = tmp_path / "predator_prey_2v2_cotrain__seed0"
    assert sorted(p.name for p in run.glob("q_table_*.json")) == [f"q_table_{a}.json" for a in ("predator_0", "predator_1", "prey_0")]
    trained = pd.read_csv(tmp_path / "predator_prey_2v2_cotrain__evaluation.csv")
    columns = ["episode", "agent", "steps", "prey_captured", "cumulative_reward", "seen_steps"]
    for policy in ("braitenberg", "random"):
        out = tmp_path / f"{policy}.csv"
        result = runner.invoke(main, ["evaluate", "predator_prey", "--policy", policy, "--table", str(run), "--scenario",
                                      "predator_prey_2v2", "--protocol", "predator_prey_2v2_cotrain", "--episodes", "10",
                                      "--steps", "30", "--seed", "1000", "--out", str(out)])  # fmt: skip
        assert result.exit_code == 0, result.output
        expected = trained[trained.policy == policy][columns].reset_index(drop=True)
        assert len(expected) == 30 and pd.read_csv(out)[columns].equals(expected)
    # Without the table the learning prey moves at random: another chase.
    result = runner.invoke(main, ["evaluate", "predator_prey", "--policy", "braitenberg", "--scenario", "predator_prey_2v2",
                                  "--protocol", "predator_prey_2v2_cotrain", "--episodes", "10", "--steps", "30", "--seed", "1000",
                                  "--out", str(tmp_path / "alone.csv")])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert not pd.read_csv(tmp_path / "alone.csv")[columns].equals(pd.read_csv(tmp_path / "braitenberg.csv")[columns])
    result = runner.invoke(main, ["evaluate", "predator_prey", "--policy", "random", "--table", str(run / "q_table_predator_0.json"),
                                  "--scenario", "predator_prey_2v2", "--episodes", "1"])  # fmt: skip
    assert result.exit_code == 2 and "holds no prey's table" in result.output
