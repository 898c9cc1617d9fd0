"""Every bad input to the command ends in one line that names the argument or file, the value and
what is allowed: a non-zero exit, no traceback, nothing left behind. A new case is one line."""

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from marl_robobo.cli import main
from marl_robobo.envs import ForagingEnv
from marl_robobo.sim.scenario import builtin_dir

TABLE = {"format": "marl_robobo.qtable/1", "task": "obstacle_avoidance", "states": ["a", "b"], "actions": ["x", "y"]}
FORAGING = ForagingEnv().task
PROTOCOL = (builtin_dir() / "protocols" / "obstacle_avoidance.toml").read_text()


def protocol_with(old: str, new: str) -> str:
    assert old in PROTOCOL
    return PROTOCOL.replace(old, new, 1)


# file name -> content (str or bytes) made in the case's folder
FILES = {
    "nan.json": json.dumps({**TABLE, "values": [[float("nan"), 0], [0, 0]]}),
    "inf.json": json.dumps({**TABLE, "values": [[float("inf"), 0], [0, 0]]}),
    "strings.json": json.dumps({**TABLE, "values": [["high", 0], [0, 0]]}),
    "ragged.json": json.dumps({**TABLE, "values": [[0], [0, 0]]}),
    "bools.json": json.dumps({**TABLE, "values": [[True, 0], [0, 0]]}),
    "nolabels.json": json.dumps({**TABLE, "states": [], "values": []}),
    "latin1.json": b"\xff\xfe{",
    "notjson.json": "values: [1, 2]",
    "other.json": json.dumps({"hello": "world"}),
    "foraging.json": json.dumps({**TABLE, "task": "foraging", "values": [[0, 0], [0, 0]]}),
    "forager.json": json.dumps({**TABLE, "task": "foraging", "states": list(FORAGING.states),
                                "actions": [a.name for a in FORAGING.actions], "values": [[0] * len(FORAGING.actions)] * len(FORAGING.states)}),
    "afile": "not a folder",
    "latin1.toml": b'name = "caf\xe9"\n',
    "dir_protocol/": None,
    "p_path_name.toml": protocol_with('name = "obstacle_avoidance"', 'name = "../../escape"'),
    "p_alpha.toml": protocol_with("alpha = 0.1", "alpha = 0.0"),
    "p_gamma.toml": protocol_with("gamma = 0.9", "gamma = 1.5"),
    "p_traces_q.toml": protocol_with("gamma = 0.9", "gamma = 0.9\ntrace_decay = 0.8"),
    "p_traces_high.toml": protocol_with('algorithm = "q_learning"', 'algorithm = "sarsa"\ntrace_decay = 1.5'),
    "p_epsilon.toml": protocol_with("step = 0.1 }", "step = -0.1 }"),
    "p_epsilon_high.toml": protocol_with("start = 0.6", "start = 1.2"),
    "p_eval_typo.toml": protocol_with('"oa_rooms"]', '"oa_romos"]'),
    "p_stage_typo.toml": protocol_with('scenario = "oa_maze"', 'scenario = "oa_maize"'),
    "p_two_robots.toml": protocol_with('scenario = "oa_maze"', 'scenario = "predator_prey"'),
    "p_env_unknown.toml": PROTOCOL + "\n[env]\nir_treshold = 8.0\n",
    "p_env_type.toml": PROTOCOL + '\n[env]\nir_threshold = "near"\n',
    "p_env_value.toml": PROTOCOL + '\n[env]\nir_priority = "sideways"\n',
    "p_refine_pp.toml": (builtin_dir() / "protocols" / "predator_prey_cotrain.toml").read_text() + "\n[refine]\nrestarts = 2\n",
}

EVAL = ["evaluate", "obstacle_avoidance", "--scenario", "oa_walls", "--episodes", "1", "--steps", "5"]
RANDOM = [*EVAL, "--policy", "random"]

# (case, arguments, what the message must say)
CASES = [
    ("NaN in a table", [*EVAL, "--table", "nan.json"], "nan.json: values: nan for state 'a', action 'x'"),
    ("inf in a table", [*EVAL, "--table", "inf.json"], "inf.json: values: inf for state 'a'"),
    ("strings in a table", [*EVAL, "--table", "strings.json"], "strings.json: values: expected numbers only"),
    ("booleans in a table", [*EVAL, "--table", "bools.json"], "bools.json: values: expected numbers only"),
    ("ragged rows", [*EVAL, "--table", "ragged.json"], "ragged.json: values: expected 2 rows of 2 numbers"),
    ("no state names", [*EVAL, "--table", "nolabels.json"], "nolabels.json: states: expected a non-empty list"),
    ("a folder as a table", [*EVAL, "--table", "dir_protocol"], "dir_protocol: a folder, not a Q-table file"),
    ("a non-UTF-8 table", [*EVAL, "--table", "latin1.json"], "latin1.json: not a Q-table (not UTF-8 text)"),
    ("a table that is not JSON", [*EVAL, "--table", "notjson.json"], "notjson.json: not a JSON Q-table"),
    ("JSON that is not a table", [*EVAL, "--table", "other.json"], "other.json: not a marl_robobo.qtable/1 file"),
    ("a table of another task", [*EVAL, "--table", "foraging.json"], "task 'foraging' where 'obstacle_avoidance' is expected"),
    ("learned without a table", EVAL, "--policy learned needs --table"),
    ("a missing table", [*EVAL, "--table", "nowhere.json"], "'nowhere.json' does not exist"),
    ("a negative train seed", ["train", "foraging", "--seed", "-1", "--out", "runs"], "'--seed': -1 is not in the range x>=0"),
    ("a negative evaluate seed", [*RANDOM, "--seed", "-3"], "'--seed': -3 is not in the range x>=0"),
    ("a negative render seed", ["render", "foraging", "--policy", "random", "--scenario", "foraging", "--seed", "-2"], "-2 is not in the range"),
    ("train --out a file", ["train", "foraging", "--epochs", "1", "--steps", "5", "--out", "afile"], "'afile' is a file"),
    ("train --out under a file", ["train", "foraging", "--epochs", "1", "--steps", "5", "--out", "afile/runs"], "cannot write to afile/runs"),
    ("evaluate --out under a file", [*RANDOM, "--out", "afile/x.csv"], "afile is a file; a folder is needed here"),
    ("evaluate --out a folder", [*RANDOM, "--out", "dir_protocol"], "'dir_protocol' is a directory"),
    ("an unknown env option", [*RANDOM, "--env-option", "ir_treshold=8"], "ir_treshold: expected an option of the obstacle_avoidance environment"),
    ("a mistyped env option", [*RANDOM, "--env-option", "ir_threshold=near"], "ir_threshold: expected a number, got 'near'"),
    ("a fractional int option", [*RANDOM, "--env-option", "reverse_speed=2.5"], "reverse_speed: expected a whole number, got 2.5"),
    ("an env option without =", [*RANDOM, "--env-option", "ir_threshold"], "expected KEY=VALUE, got 'ir_threshold'"),
    ("an env option the env refuses", [*RANDOM, "--env-option", "ir_priority=sideways"], "sideways"),
    ("foraging on a map without food", ["evaluate", "foraging", "--policy", "random", "--scenario", "oa_walls"], "needs food"),
    ("one robot's task on two robots", ["evaluate", "obstacle_avoidance", "--policy", "random", "--scenario", "predator_prey"], "one-robot task"),
    ("a chase without a prey", ["evaluate", "predator_prey", "--policy", "random", "--scenario", "oa_walls"], "needs robots of role"),
    ("an unknown scenario", ["evaluate", "foraging", "--policy", "random", "--scenario", "atlantis"], "no built-in scenario named 'atlantis'"),
    ("a non-UTF-8 scenario", ["evaluate", "foraging", "--policy", "random", "--scenario", "latin1.toml"], "latin1.toml: <file>: expected UTF-8 text"),
    ("a folder as a scenario", ["rollout", "dir_protocol"], "no scenario file at dir_protocol"),
    ("render to a text file", ["render", "foraging", "--policy", "random", "--scenario", "foraging", "--out", "x.txt"], "a video file ends in .gif or .mp4"),
    ("render at size 0", ["render", "foraging", "--policy", "random", "--scenario", "foraging", "--size", "0"], "'--size': 0 is not in the range"),
    ("rollout at 0 fps", ["rollout", "--fps", "0"], "'--fps': 0.0 is not in the range 0<x<=120"),
    ("rollout of -5 steps", ["rollout", "--steps", "-5"], "'--steps': -5 is not in the range x>=1"),
    ("rollout at size 0", ["rollout", "--size", "0"], "'--size': 0 is not in the range"),
    ("rollout to a text file", ["rollout", "--out", "x.txt"], "a video file ends in .gif or .mp4"),
    ("an unknown protocol", ["train", "juggling"], "no built-in protocol named 'juggling'"),
    ("evaluate under an unknown protocol", [*RANDOM, "--protocol", "juggling"], "Invalid value for --protocol: no built-in protocol named 'juggling'"),
    ("a non-UTF-8 protocol", ["train", "latin1.toml"], "latin1.toml: <file>: expected UTF-8 text"),
    ("a protocol named like a path", ["train", "p_path_name.toml"], "name: expected a plain name"),
    ("alpha 0", ["train", "p_alpha.toml"], "learning.alpha: expected a learning rate in (0, 1], got 0.0"),
    ("gamma above 1", ["train", "p_gamma.toml"], "learning.gamma: expected a discount in [0, 1], got 1.5"),
    ("traces on Q-learning", ["train", "p_traces_q.toml"], "learning.trace_decay: expected 0 unless algorithm = \"sarsa\""),
    ("a trace decay above 1", ["train", "p_traces_high.toml"], "learning.trace_decay: expected a trace decay (lambda) in [0, 1], got 1.5"),
    ("a rising epsilon", ["train", "p_epsilon.toml"], "stages[0].epsilon.step: expected a value >= 0, got -0.1"),
    ("epsilon above 1", ["train", "p_epsilon_high.toml"], "stages[0].epsilon.start: expected a value >= 0 and <= 1, got 1.2"),
    ("an evaluation scenario typo", ["train", "p_eval_typo.toml"], "evaluation.scenarios[3]: expected a built-in scenario"),
    ("a stage scenario typo", ["train", "p_stage_typo.toml"], "stages[2].scenario: expected a built-in scenario"),
    ("a one-robot stage on two robots", ["train", "p_two_robots.toml"], "on predator_prey (predator_prey.toml: obstacle_avoidance is a one-robot task"),
    ("an unknown protocol env option", ["train", "p_env_unknown.toml"], "env.ir_treshold: expected an option of the obstacle_avoidance environment"),
    ("a mistyped protocol env option", ["train", "p_env_type.toml"], "env.ir_threshold: expected a number, got 'near'"),
    ("a protocol env value refused", ["train", "p_env_value.toml"], "p_env_value.toml: env: expected options the obstacle_avoidance environment accepts"),
    ("refinement of a co-trained chase", ["train", "p_refine_pp.toml"], "refine: expected no [refine] table where more than one robot learns"),
    ("a table with a baseline", [*RANDOM, "--table", "nan.json"], "--table is for --policy learned"),
    ("a sweep value the protocol refuses", ["sweep", "foraging", "--set", "alpha=0,0.1", "--seeds", "0", "--out", "sw"], "learning.alpha: expected a learning rate in (0, 1]"),
    ("a sweep env value of the wrong type", ["sweep", "foraging", "--set", "ir_threshold=near", "--seeds", "0", "--out", "sw"], "env.ir_threshold: expected a number, got 'near'"),
    ("a sweep evaluation map typo", ["sweep", "foraging", "--set", "alpha=0.1", "--seeds", "0", "--evaluate", "forage", "--out", "sw"], "no built-in scenario named 'forage'"),
    ("a transfer of no run", ["transfer", "dir_protocol", "--episodes", "1"], "dir_protocol"),
    ("an unknown reality profile", ["fake-robobo", "--profile", "mars"], "mars"),
    ("a frame size without a height", ["fake-robobo", "--frame-size", "480"], "expected WIDTHxHEIGHT in pixels, such as 480x640, got '480'"),
    ("a field of view of 180 degrees", ["fake-robobo", "--fov", "180"], "'--fov': 180.0 is not in the range 0<x<180"),
    ("a fake robot driving a robot its scenario lacks", ["fake-robobo", "--scenario", "predator_prey", "--driven", "prey_9"],
     "Invalid value for --driven: predator_prey has no robot 'prey_9'; its robots are predator_0, prey_0"),
    ("a fake robot's opponents from a folder of no tables", ["fake-robobo", "--scenario", "predator_prey_learning", "--tables", "dir_protocol"],
     "Invalid value for --tables: dir_protocol holds no predator-prey tables"),
    ("a frame size for a real robot", ["deploy", "forager.json", "--robot", "192.0.2.1", "--frame-size", "480x640"], "--frame-size is for --robot sim:SCENARIO"),
    ("a real robot run until a capture", ["deploy", "forager.json", "--robot", "192.0.2.1", "--until-capture"],
     "Invalid value for --until-capture: ends a run at a fake robot's capture, for --robot sim:SCENARIO: a real robot cannot tell one"),
    ("a run until a capture out of a chase", ["deploy", "forager.json", "--robot", "sim:foraging", "--until-capture"],
     "Invalid value for --until-capture: ends a run at a fake robot's capture: foraging is not a chase scenario"),
    ("a phone narrower than the simulated camera", ["deploy", "forager.json", "--robot", "sim:foraging", "--camera-fov", "50", "--steps", "1"],
     "Invalid value for --camera-fov: a phone camera with a 50 degree horizontal field of view sees less"),
]


@pytest.fixture
def folder(tmp_path, monkeypatch):
    for name, content in FILES.items():
        path = tmp_path / name
        if content is None:
            path.mkdir()
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("case, args, expected", CASES, ids=[c[0] for c in CASES])
def test_a_bad_input_is_one_clear_line(folder, case, args, expected):
    before = {p.relative_to(folder) for p in folder.rglob("*")}
    result = CliRunner().invoke(main, args)
    assert result.exit_code in (1, 2), result.output
    assert isinstance(result.exception, SystemExit), f"{case}: {result.exception!r}"  # not an unhandled exception
    assert "Traceback" not in result.output
    error = [line for line in result.output.splitlines() if line.startswith("Error: ")]
    assert len(error) == 1 and expected in error[0], result.output
    left = {p.relative_to(folder) for p in folder.rglob("*")} - before
    assert not [p for p in left if p.parts[0] != "runs" or list((folder / p).glob("*seed*"))], f"{case} left {left}"


def test_cases_cover_the_commands():
    commands = {args[0] for _, args, _ in CASES}
    assert {"evaluate", "train", "render", "rollout", "transfer", "fake-robobo", "deploy"} <= commands
    assert len(CASES) >= 50


def test_a_good_input_of_the_same_kind_passes(folder):
    """The cases fail for their own reason: the same commands with good inputs work."""
    result = CliRunner().invoke(main, [*RANDOM, "--env-option", "ir_threshold=8", "--env-option", "reverse_speed=30.0"])
    assert result.exit_code == 0, result.output
    protocol = Path("good.toml")
    protocol.write_text(PROTOCOL + "\n[env]\nir_threshold = 8\n")
    result = CliRunner().invoke(main, ["train", "good.toml", "--epochs", "1", "--steps", "5", "--no-evaluate", "--out", "runs"])
    assert result.exit_code == 0, result.output
