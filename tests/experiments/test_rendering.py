"""GIF frames a newcomer can read: a caption band with a legend, and rings at crashes,
eaten items and captures."""

import numpy as np

from marl_robobo.experiments.rendering import CAPTURE, CRASH, EATEN, MARK_FRAMES, render_chase, render_episode


class Forwards:
    """Drives straight on, into the first wall."""

    name = "forwards"

    def check(self, env):
        self.action = [a.name for a in env.task.actions].index("forwards")

    def act(self, state, info, rng):
        return self.action


def shows(frame: np.ndarray, colour) -> bool:
    return bool((frame == np.array(colour, np.uint8)).all(axis=-1).any())


def test_frames_carry_a_caption_band_and_every_crash_is_ringed():
    from marl_robobo.envs.single_agent import ObstacleAvoidanceEnv

    frames = render_episode(Forwards(), "obstacle_avoidance", "oa_walls", 80, seed=3, size=200, label="a test, seed 3")
    env = ObstacleAvoidanceEnv(scenario="oa_walls", render_mode="rgb_array", render_size=200)
    env.reset(seed=3)
    plain = env.render()
    assert frames[0].shape[0] > plain.shape[0] and frames[0].shape[1] == plain.shape[1]
    band = frames[0][plain.shape[0]:]
    assert band.min() < 100 and band.max() > 200  # dark text and swatches on a light band
    ringed = [k for k, f in enumerate(frames) if shows(f[: plain.shape[0]], CRASH)]
    assert ringed, "driving straight into a wall crashes, and the crash is ringed"
    assert not shows(frames[0][: plain.shape[0]], CRASH)  # nothing before the first step


def test_eaten_items_and_a_capture_are_ringed():
    from marl_robobo.envs.predator_prey_v0 import parallel_env
    from marl_robobo.envs.single_agent import ForagingEnv
    from marl_robobo.experiments.policies import BraitenbergPolicy

    env = ForagingEnv(render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    height = env.render().shape[0]  # the legend's swatches below show the ring colours too
    frames = render_episode(BraitenbergPolicy(), "foraging", "foraging", 150, seed=0, size=200)
    assert any(shows(f[:height], EATEN) for f in frames)
    chase = parallel_env(render_mode="rgb_array", render_size=200)
    chase.reset(seed=0)
    height = chase.render().shape[0]
    frames = render_chase({}, "predator_prey", 300, seed=0, size=200, policy="braitenberg")
    assert len(frames) < 301 and shows(frames[-1][:height], CAPTURE)  # the capture ends the episode, ringed
    assert 1 <= sum(shows(f[:height], CAPTURE) for f in frames) <= MARK_FRAMES


def test_a_chase_whose_agents_leave_it_keeps_every_frame_the_same_size(tmp_path):
    """A learning prey caught leaves the agents, and every caught prey leaves the map, yet the
    caption keeps a line per agent: frames of one size, which a GIF needs."""
    from marl_robobo.envs.predator_prey_v0 import parallel_env
    from marl_robobo.sim.render import save_video

    for scenario in ("predator_prey_learning", "predator_prey_2v2"):
        chase = parallel_env(scenario=scenario, render_mode="rgb_array", render_size=200)
        chase.reset(seed=0)
        height = chase.render().shape[0]
        frames = render_chase({}, scenario, 300, seed=0, size=200, policy="braitenberg")
        assert len(frames) < 301 and len({f.shape for f in frames}) == 1, scenario  # every prey caught, in frames of one size
        rings = [k for k, f in enumerate(frames) if shows(f[:height], CAPTURE)]
        assert rings and rings[-1] == len(frames) - 1
        if scenario == "predator_prey_2v2":  # two captures, ringed apart
            assert rings[0] < len(frames) - 1 - MARK_FRAMES
    assert save_video(frames, tmp_path / "chase.gif", 5).stat().st_size > 1000
