"""Wall time of a sweep on 1 and on 2 local workers, and the engine's overhead per run.

The first figure is a sweep of 2 settings x 20 seeds of ``obstacle_avoidance_explore`` (every
run trained and evaluated in full), on 1 worker and then on 2; the second, a sweep of runs of
one step, whose time is almost all the engine's (start-up, pickling, scheduling), on the local
backend and on a local Dask cluster. Run: ``python benchmarks/bench_sweep.py``.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.sweep import sweep


def timed(**kwargs) -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        table = sweep(out=out, progress=False, **kwargs)
        elapsed = time.perf_counter() - start
    failed = int((table.status != "ok").sum())
    if failed:
        raise RuntimeError(f"{failed} runs failed")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocol", default="obstacle_avoidance_explore")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--short-runs", type=int, default=40)
    args = parser.parse_args()
    protocol = load_protocol(args.protocol)
    grid = {"learning.alpha": [0.1, 0.2]}
    runs = 2 * args.seeds
    one = timed(protocol=protocol, axes=grid, seeds=list(range(args.seeds)), workers=1)
    two = timed(protocol=protocol, axes=grid, seeds=list(range(args.seeds)), workers=2)
    print(f"{args.protocol}, {runs} runs (2 settings x {args.seeds} seeds), trained and evaluated in full:")
    print(f"  1 worker {one:.1f} s, 2 workers {two:.1f} s: {two / one:.2f} of the time")
    short = {"protocol": protocol, "axes": {"learning.alpha": [0.1, 0.2]}, "seeds": list(range(args.short_runs // 2)),
             "epochs": 1, "steps": 1, "episodes": 1, "evaluate": ["oa_walls"]}  # fmt: skip
    for backend in ("local", "dask"):
        for workers in (1, 2) if backend == "local" else (2,):
            elapsed = timed(workers=workers, backend=backend, **short)
            print(f"  {args.short_runs} one-step runs on {backend} with {workers} worker(s): {elapsed:.1f} s, "
                  f"{1000 * elapsed / args.short_runs:.0f} ms a run")  # fmt: skip


if __name__ == "__main__":
    main()
