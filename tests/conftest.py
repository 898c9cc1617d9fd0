import textwrap

import pytest

from marl_robobo.sim import parse_scenario


@pytest.fixture
def make_scenario():
    """Build a scenario from TOML text; the arena is 2 m square unless the text says otherwise."""

    def make(body: str = "", robots: str | None = None, arena: str = "width = 2.0\nlength = 2.0"):
        robots = robots if robots is not None else '[[robots]]\nname = "robot_0"\nstart = { x = 1.0, y = 1.0 }'
        text = f'name = "test"\n[arena]\n{arena}\n{textwrap.dedent(body)}\n{textwrap.dedent(robots)}\n'
        return parse_scenario(text, "test.toml")

    return make
