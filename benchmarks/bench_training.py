"""Wall time of the paper's training protocols: obstacle avoidance (15 epochs of 1000 steps
on three maps) and foraging (10 epochs of up to 1000 steps), 25,000 training steps in all.

Run: ``python benchmarks/bench_training.py``. It trains into a temporary directory, with the
per-epoch checkpoints of a real run, on one process.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from marl_robobo.experiments.protocols import load_protocol
from marl_robobo.experiments.training import train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    best = {}
    for _ in range(args.repeats):
        for name in ("obstacle_avoidance", "foraging"):
            with tempfile.TemporaryDirectory() as out:
                start = time.perf_counter()
                metrics = train(load_protocol(name), args.seed, out, resume=False, progress=False)
                elapsed = time.perf_counter() - start
            steps = int(metrics.steps.sum())
            if name not in best or elapsed < best[name][0]:
                best[name] = (elapsed, steps)
    total_time = sum(t for t, _ in best.values())
    total_steps = sum(s for _, s in best.values())
    for name, (elapsed, steps) in best.items():
        print(f"{name:<20} {steps:>6} steps {elapsed:6.2f} s  {steps / elapsed:8,.0f} steps/s")
    print(f"{'both protocols':<20} {total_steps:>6} steps {total_time:6.2f} s  (best of {args.repeats}; target < 5 s)")


if __name__ == "__main__":
    main()
