"""Every script in examples/ runs, on a tiny budget, as a user would start it."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# (script, tiny-budget arguments, the line it must print, a module it needs)
CASES = [
    ("sb3_ppo_foraging.py", ["--timesteps", "1024", "--envs", "2", "--episodes", "1"], "PPO after 1024 steps:", "stable_baselines3"),
    ("supersuit_sb3_predator.py", ["--timesteps", "1024", "--envs", "2", "--episodes", "1"], "PPO predator after 1024 steps:", "supersuit"),
    ("torchrl_collector.py", ["--frames", "400", "--batch", "200"], "collected 400 frames in batches of 200", "torchrl"),
    # RLlib pins an older Gymnasium: .ci/run runs this one in a virtual environment of its own.
    ("rllib_predator_prey.py", ["--iterations", "1", "--batch", "500", "--episodes", "1"], "RLlib PPO after 500 agent steps:",
     "ray.rllib"),
]


def test_every_example_is_run_here():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(c[0] for c in CASES)


@pytest.mark.parametrize("script, args, expected, module", CASES, ids=[c[0] for c in CASES])
def test_example_runs(tmp_path, script, args, expected, module):
    pytest.importorskip(module)
    result = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=tmp_path, capture_output=True, text=True,
                            timeout=600)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert expected in result.stdout, result.stdout
