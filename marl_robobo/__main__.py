"""``python -m marl_robobo``: the ``marl-robobo`` command."""

from marl_robobo.cli import main

main()
