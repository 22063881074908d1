"""The input fuzz of issue 11: hundreds of seeded cases per input kind, each run as a
real `flighttest` process, against the exit-code contract (0 success, 1 a flight or
criterion failed, 2 bad input, 3 internal error; never a traceback).

    .venv/bin/python bench/fuzz.py [--quick] [--cases N] [--kinds map,mission,...] [--jobs 2] [--in-process]

Besides the input kinds (tests/fuzz_inputs.py), the adversarial kinds of issue 23
(tests/fuzz_adversarial.py): "signal" (a stop signal at a random moment), "full disk"
(a small tmpfs filled to a random level, where mount is allowed), "special file" (a
FIFO, /dev/zero, /dev/full, a directory where a file should be), "concurrent" (two
writers of one output) — each also checked for nothing lost (recordings read back, no
half-written file left). They run as processes only, and --cases applies to them too
(each is a few seconds of real flying or planning).

Prints per kind: cases, clean, tracebacks (exit 3 or a traceback), wrong successes
(certainly bad input accepted; for missions: an impossible mission flown rather than
refused), hung (no end within 10 minutes), the exit codes seen, and the time per case
as a ratio to the fastest kind's (the baseline of this run). --quick: 20 cases a kind.
The failing cases are listed with their seed, so `--kinds K --seed S --cases 1`
replays one.
"""
from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from fuzz_adversarial import ADVERSARIAL, prepare  # noqa: E402
from fuzz_inputs import KINDS, run_as_process, run_in_process, seeds, small_las  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="20 cases per kind")
    parser.add_argument("--cases", type=int, default=330, help="cases per kind (default 330)")
    parser.add_argument("--kinds", default=",".join([*KINDS, *ADVERSARIAL]),
                        help=f"comma-separated: {', '.join([*KINDS, *ADVERSARIAL])}")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    parser.add_argument("--in-process", action="store_true",
                        help="run each case through main() in this process, one at a time (no interpreter "
                             "start per case: several times faster; the same contract)")
    args = parser.parse_args()
    cases_per_kind = 20 if args.quick else args.cases
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in KINDS and k not in ADVERSARIAL]
    if unknown:
        parser.error(f"unknown kind(s) {unknown}; known: {', '.join([*KINDS, *ADVERSARIAL])}")
    with tempfile.TemporaryDirectory() as root:
        root = Path(root)
        base = seeds(small_las(root / "seed.las"))
        rows, failures = [], []
        for kind in kinds:
            started = time.perf_counter()
            if kind in ADVERSARIAL:   # processes of their own, one case at a time (signals, mounts)
                work = prepare(root / "adversarial")
                results = []
                for k in range(cases_per_kind):
                    results.append(ADVERSARIAL[kind](args.seed + k, work))
                    print(f"\r{kind}: {k + 1}/{cases_per_kind}", end="", file=sys.stderr, flush=True)
                print(file=sys.stderr)
                rows.append(_row(kind, results, time.perf_counter() - started))
                failures += [r for r in results if not r.clean]
                continue
            cases = [KINDS[kind](args.seed + k, base) for k in range(cases_per_kind)]
            done = 0

            def run(case):
                nonlocal done
                folder = Path(tempfile.mkdtemp(dir=root))
                result = run_in_process(case, folder) if args.in_process else run_as_process(case, folder)
                done += 1
                print(f"\r{kind}: {done}/{len(cases)}", end="", file=sys.stderr, flush=True)
                return result

            if args.in_process:  # main() installs signal handlers: the main thread only
                results = [run(case) for case in cases]
            else:
                with ThreadPoolExecutor(max_workers=args.jobs) as pool:
                    results = list(pool.map(run, cases))
            print(file=sys.stderr)
            rows.append(_row(kind, results, time.perf_counter() - started))
            failures += [r for r in results if not r.clean]
    fastest = min(row[-1] for row in rows)
    print(f"\n{'kind':<14}{'cases':>6}{'clean':>7}{'tracebacks':>11}{'wrong ok':>9}{'hung':>6}  "
          f"{'s/case':>7}{'ratio':>7}  exit codes")
    for kind, n, clean, tb, wrong, hung, codes, per_case in rows:
        print(f"{kind:<14}{n:>6}{clean:>7}{tb:>11}{wrong:>9}{hung:>6}  {per_case:>7.2f}{per_case / fastest:>7.1f}  "
              + ", ".join(f"{k}: {v}" for k, v in codes.items()))
    for r in failures[:40]:
        last = next((line for line in reversed(r.stderr.splitlines()) if line.strip()), "")
        print(f"  {r.case.kind} seed {r.case.seed} ({r.case.what}): exit {r.code}: {last[:200]}")
    return 0


def _row(kind: str, results: list, elapsed: float) -> tuple:
    codes = collections.Counter("hung" if r.code is None else r.code for r in results)
    return (kind, len(results), sum(r.clean for r in results), sum(r.traceback for r in results),
            sum(r.wrong_success for r in results), codes["hung"],
            dict(sorted((str(k), v) for k, v in codes.items())), elapsed / len(results))


if __name__ == "__main__":
    sys.exit(main())
