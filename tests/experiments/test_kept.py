"""Kept scores follow the code that made them: the library's digest covers its modules, data
and built-in files, and a kept score made by other code is not taken."""

import shutil
from pathlib import Path

import pytest

import marl_robobo
from marl_robobo.experiments import runs as runs_module
from marl_robobo.experiments.runs import code_digest, library_digest, run_digest
from marl_robobo.experiments.training import train
from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.transfer import transfer_run
from marl_robobo.sim.scenario import builtin_file, builtin_names


@pytest.fixture(scope="module")
def copy(tmp_path_factory):
    """A copy of the installed library's package and built-in files, to edit."""
    root = tmp_path_factory.mktemp("library")
    package, scenarios = root / "marl_robobo", root / "scenarios"
    shutil.copytree(Path(marl_robobo.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__", "scenarios"))
    for folder in ("", "protocols", "reality"):  # the built-in files, wherever and however they are installed
        (scenarios / folder).mkdir(parents=True, exist_ok=True)
        for name in builtin_names(folder):
            (scenarios / folder / f"{name}.toml").write_bytes(builtin_file(folder, name).read_bytes())
    return package, scenarios


def test_the_digest_of_a_copy_is_the_installed_librarys(copy):
    assert library_digest(*copy) == code_digest()


@pytest.mark.parametrize("edited", ["sim/world.py", "sim/data/FrontC_readings_hardware.txt", "reality/robobo_hardware.toml", "protocols/foraging.toml"])
def test_an_edit_to_a_module_a_data_file_or_a_built_in_file_changes_the_digest(copy, edited):
    package, scenarios = copy
    path = (package / edited) if (package / edited).exists() else (scenarios / edited)
    assert path.is_file(), path
    before, text = library_digest(*copy), path.read_bytes()
    try:
        path.write_bytes(text + b"\n")
        assert library_digest(*copy) != before
    finally:
        path.write_bytes(text)
    assert library_digest(*copy) == before


def test_compiled_files_and_other_files_do_not_change_the_digest(copy):
    package, scenarios = copy
    before = library_digest(*copy)
    (package / "__pycache__").mkdir(exist_ok=True)
    (package / "__pycache__" / "cli.cpython-311.py").write_text("compiled")
    (scenarios / "notes.md").write_text("a user's notes")
    try:
        assert library_digest(*copy) == before
    finally:
        shutil.rmtree(package / "__pycache__")
        (scenarios / "notes.md").unlink()


def test_a_score_kept_by_other_code_is_made_again(tmp_path, monkeypatch):
    run = tmp_path / "run"
    train(load_protocol("obstacle_avoidance").scaled(epochs=1, steps=20), 0, run, progress=False)
    keep = tmp_path / "kept"
    first = transfer_run(run, ["stress"], episodes=1, steps=20, keep=keep)
    assert len(list(keep.glob("*.csv"))) == 1
    before = run_digest(run).hexdigest()
    monkeypatch.setattr(runs_module, "code_digest", lambda: "0" * 64)  # as after an edit to the simulator
    assert run_digest(run).hexdigest() != before
    again = transfer_run(run, ["stress"], episodes=1, steps=20, keep=keep)
    assert len(list(keep.glob("*.csv"))) == 2  # scored again, under another name
    assert again.equals(first)  # the same code underneath: the same scores
