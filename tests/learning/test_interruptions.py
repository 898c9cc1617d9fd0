"""A run killed at any write resumes to the end an uninterrupted run reaches, bit for bit; a run
folder has one writer at a time; ``--fresh`` starts from nothing."""

import contextlib
import dataclasses
import json
import os
import stat
import threading

import numpy as np
import pandas as pd
import pytest

from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.runs import RunDirectory, RunLocked, load_tables, locked
from marl_robobo.experiments.training import train


class Killed(BaseException):
    """What a kill looks like to the code: it stops at a write and nothing after it runs."""


def killing_at(monkeypatch, write: int) -> list:
    """Make the ``write``-th atomic write (0-based) die before its rename; returns the count."""
    real, count = os.replace, [0]

    def replace(src, dst, *args, **kwargs):
        if count[0] == write:
            raise Killed(f"killed at write {write}: {dst}")
        count[0] += 1
        return real(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", replace)
    return count


def snapshot(folder) -> dict:
    """Everything a finished run leaves that a user reads: metrics, tables, refinement scores."""
    tables = {name: (t.values.tobytes(), json.dumps(t.metadata, sort_keys=True)) for name, t in load_tables(folder).items()}
    files = {p.name: p.read_text() for p in (folder / "metrics.csv", folder / "refine.csv") if p.exists()}
    files |= {str(p.relative_to(folder)): p.read_text() for p in sorted(folder.glob("snapshots/*/*.json"))}  # co-training's
    return {"tables": tables, "files": files}


def refined_tiny():
    protocol = load_protocol("obstacle_avoidance_refined").scaled(epochs=1, steps=25)
    return dataclasses.replace(protocol, refine=dataclasses.replace(protocol.refine, restarts=2, rounds=1, starts=1))


PROTOCOLS = {
    "single robot": lambda: load_protocol("foraging").scaled(epochs=3, steps=25),
    "co-training, two tables": lambda: load_protocol("predator_prey_cotrain").scaled(epochs=3, steps=15),  # snapshots too
    "refined": refined_tiny,
}


@pytest.mark.parametrize("case", list(PROTOCOLS))
def test_a_kill_at_every_write_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch, case):
    protocol = PROTOCOLS[case]()
    with monkeypatch.context() as m:
        writes = killing_at(m, -1)
        whole = train(protocol, seed=4, out_dir=tmp_path / "whole", progress=False)
    expected, n_writes = snapshot(tmp_path / "whole"), writes[0]
    if protocol.cotraining.snapshot_every:
        assert {"snapshots/epoch002/q_table_prey_0.json", "snapshots/epoch003/q_table_predator_0.json"} <= set(expected["files"])
    assert n_writes >= 3 * protocol.total_epochs
    resumed_identically = 0
    for k in range(n_writes):
        folder = tmp_path / f"kill{k}"
        with monkeypatch.context() as m:
            killing_at(m, k)
            with pytest.raises(Killed):
                train(protocol, seed=4, out_dir=folder, progress=False)
        (folder / ".q_table.json.999.tmp").write_text("{")  # what a kill inside a write leaves
        metrics = train(protocol, seed=4, out_dir=folder, progress=False)
        pd.testing.assert_frame_equal(metrics.reset_index(drop=True), whole.reset_index(drop=True))
        assert snapshot(folder) == expected, f"killed at write {k} of {n_writes}"
        assert not list(folder.rglob(".*.tmp"))
        resumed_identically += 1
    assert resumed_identically == n_writes


def test_run_files_are_readable_by_everyone(tmp_path):
    train(load_protocol("foraging").scaled(epochs=1, steps=10), seed=0, out_dir=tmp_path, progress=False)
    old_umask = os.umask(0o022)
    os.umask(old_umask)
    for path in tmp_path.iterdir():
        if path.name != ".lock":
            assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~old_umask, path.name


def test_a_second_writer_is_refused_naming_the_first(tmp_path):
    run = RunDirectory(tmp_path / "run")
    with locked(run):
        with pytest.raises(RunLocked, match=rf"run is being written by process {os.getpid()} on .* since"):
            train(load_protocol("foraging").scaled(epochs=1, steps=10), seed=0, out_dir=run.path, progress=False)
    # released: the same folder trains now
    train(load_protocol("foraging").scaled(epochs=1, steps=10), seed=0, out_dir=run.path, progress=False)


def test_two_trainings_into_one_folder_at_once_do_not_interleave(tmp_path):
    protocol = load_protocol("foraging").scaled(epochs=2, steps=200)
    other = dataclasses.replace(protocol, learning=dataclasses.replace(protocol.learning, alpha=0.5))
    outcomes = {}

    def run(name, p):
        try:
            outcomes[name] = train(p, seed=0, out_dir=tmp_path, progress=False)
        except RunLocked as err:
            outcomes[name] = err

    threads = [threading.Thread(target=run, args=(n, p)) for n, p in (("a", protocol), ("b", other))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    refused = [n for n, o in outcomes.items() if isinstance(o, RunLocked)]
    finished = [n for n, o in outcomes.items() if isinstance(o, pd.DataFrame)]
    assert len(refused) == 1 and len(finished) == 1
    config = json.loads((tmp_path / "config.json").read_text())
    alpha = {"a": 0.1, "b": 0.5}[finished[0]]
    assert config["protocol"]["learning"]["alpha"] == alpha
    assert load_tables(tmp_path)["agent"].hyperparameters["alpha"] == alpha


def test_fresh_clears_the_old_run_whole(tmp_path):
    long = load_protocol("obstacle_avoidance_refined").scaled(epochs=1, steps=10)
    long = dataclasses.replace(long, refine=dataclasses.replace(long.refine, restarts=2, rounds=1, starts=1))
    train(long, seed=0, out_dir=tmp_path, progress=False, stop_after=1)  # leaves restart0/ and its checkpoint
    assert (tmp_path / "restart0" / "checkpoint.json").exists()
    short = load_protocol("foraging").scaled(epochs=1, steps=10)
    metrics = train(short, seed=0, out_dir=tmp_path, resume=False, progress=False)
    assert len(metrics) == 1 and not (tmp_path / "restart0").exists()
    checkpoint = json.loads((tmp_path / "checkpoint.json").read_text())
    assert checkpoint["completed_epochs"] == 1 and checkpoint["tables"]["agent"]["task"] == "foraging"


def test_resume_rewrites_files_a_kill_left_behind_the_checkpoint(tmp_path):
    protocol = load_protocol("foraging").scaled(epochs=2, steps=20)
    whole = train(protocol, seed=1, out_dir=tmp_path / "whole", progress=False)
    train(protocol, seed=1, out_dir=tmp_path / "cut", progress=False, stop_after=1)
    (tmp_path / "cut" / "metrics.csv").write_text("epoch\n0\n0\n")  # a duplicate row from an older, torn write
    (tmp_path / "cut" / "q_table.json").write_text((tmp_path / "whole" / "q_table.json").read_text())
    resumed = train(protocol, seed=1, out_dir=tmp_path / "cut", progress=False)
    pd.testing.assert_frame_equal(whole, resumed)
    assert np.array_equal(load_tables(tmp_path / "cut")["agent"].values, load_tables(tmp_path / "whole")["agent"].values)


def test_a_terminated_training_stops_its_workers_and_resumes(tmp_path):
    """SIGTERM (``kill``, ``timeout``, a batch scheduler) ends a parallel training with its
    workers, as Ctrl-C does; left alone they would go on with the seeds handed to them."""
    import signal
    import subprocess
    import sys
    import time

    runs, log = tmp_path / "runs", tmp_path / "stderr.txt"
    command = [sys.executable, "-m", "marl_robobo", "train", "obstacle_avoidance", "--seeds", "3", "--workers", "2",
               "--out", str(runs), "--no-evaluate", "--epochs", "2", "--steps", "4000"]  # fmt: skip
    with log.open("wb") as stderr:
        main = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=stderr)
    try:
        deadline = time.monotonic() + 120
        # both workers are training once two seeds' locks name their writers
        while sum(p.read_text().startswith("process") for p in runs.glob("*/.lock")) < 2:
            assert main.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "no two seeds started"
            time.sleep(0.1)
        started = {p.name for p in runs.iterdir()}
        main.send_signal(signal.SIGTERM)
        status = main.wait(timeout=60)
        # no process of the training's session is left
        while True:
            try:
                os.killpg(main.pid, 0)
            except ProcessLookupError:
                break
            assert time.monotonic() < deadline, "a worker outlived the terminated training"
            time.sleep(0.1)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(main.pid, signal.SIGKILL)
    assert status == 128 + signal.SIGTERM
    time.sleep(2)
    assert {p.name for p in runs.iterdir()} == started  # nothing went on with the other seeds
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=600)
    assert len(list(runs.glob("*/q_table.json"))) == 3
