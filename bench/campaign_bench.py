"""How the scenario runner scales with concurrent flights on this machine.

Flies the `smoke` scenario (VWSGA+ on a 40 x 40 m Monte Carlo map, embedded SITL)
for N trials with 1 and with 2 flights at a time (LocalExecutor) and with a process
pool of 2 (FuturesExecutor, the path a Dask cluster uses), and prints wall time per
flight and each run's throughput as a ratio to the one-at-a-time run measured here.

    .venv/bin/python bench/campaign_bench.py [--quick] [--trials N] [--speedup S]
"""
from __future__ import annotations

import argparse
import asyncio
import tempfile
import time
from pathlib import Path

from scenarios.executors import FuturesExecutor, LocalExecutor, process_pool
from scenarios.registry import find_scenario
from scenarios.runner import run_scenario


async def _timed(scenario, executor, out: Path) -> tuple[float, int, int]:
    start = time.monotonic()
    result = await run_scenario(scenario, out=out, executor=executor, progress=False)
    done = sum(o.status == "completed" for o in result.outcomes)
    return time.monotonic() - start, done, len(result.outcomes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 trials per configuration")
    parser.add_argument("--trials", type=int, default=4, help="flights per configuration (default 4)")
    parser.add_argument("--speedup", type=float, default=40.0)
    args = parser.parse_args()
    trials = 2 if args.quick else args.trials
    scenario = find_scenario("smoke").with_options(trials=trials, speedup=args.speedup)

    configs = [("local, 1 at a time", lambda: LocalExecutor(1)),
               ("local, 2 at a time", lambda: LocalExecutor(2)),
               ("process pool of 2", lambda: FuturesExecutor(process_pool(2), 2))]
    print(f"smoke scenario, {trials} flights per configuration, speed-up {args.speedup:g}")
    baseline = None
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in configs:
            executor = make()
            wall, done, total = asyncio.run(_timed(scenario, executor, Path(tmp)))
            if isinstance(executor, FuturesExecutor):
                executor.pool.shutdown()
            per_flight = wall / total
            baseline = baseline or per_flight
            print(f"  {name:20s} {done}/{total} completed, {per_flight:6.1f} s wall per flight, "
                  f"throughput x{baseline / per_flight:.2f} of one at a time")


if __name__ == "__main__":
    main()
