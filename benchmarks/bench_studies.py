"""Study throughput: runs per minute of one mission study on 1 and on 2 local workers.

Run from the repository root::

    python benchmarks/bench_studies.py            # 40 lunar missions per worker count
    python benchmarks/bench_studies.py --runs 12  # quicker

The study is ``studies/robustness-moon.yaml`` cut to its first ``--runs`` runs (every
controller on the same drawn rigs, the controllers on the nominal model): the same kind of
run as the 3000-run study, so the per-run cost is representative. Each worker count runs
the study into a fresh temporary folder with ``sgo_drake.studies.run_study``; the wall time
includes spawning the workers (they import pydrake) and writing the final files. The two
tables must be equal but for the timing columns (checked). No timing here is an assertion.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _machine import load_average, machine_lines, table  # noqa: E402

from sgo_drake.studies import run_study  # noqa: E402
from sgo_drake.studies.spec import load_spec  # noqa: E402

SPEC = Path(__file__).resolve().parent.parent / "studies" / "robustness-moon.yaml"


def spec_text(runs: int) -> str:
    """The robustness spec with ``samples`` cut so that it has at least ``runs`` runs."""
    text = SPEC.read_text()
    controllers = 3
    samples = max(1, -(-runs // controllers))
    return text.replace("samples: 1000", f"samples: {samples}")


def rows_without_timing(path: Path) -> list:
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="runs per worker count")
    args = parser.parse_args(argv)
    text = spec_text(args.runs)
    spec = load_spec(text, text=True)
    print("# bench_studies: study throughput on local workers\n")
    for line in machine_lines():
        print(line)
    print(f"- load average at start: {load_average()}")
    print(f"- study: {SPEC.name} cut to {spec.n_runs} runs (mission-moon, 2.2 s simulated)\n")
    rows, tables = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            out = Path(tmp) / f"w{workers}"
            start = time.perf_counter()
            run_study(spec, out, workers=workers)
            wall = time.perf_counter() - start
            tables[workers] = rows_without_timing(out / "results.csv")
            rows.append([str(workers), str(spec.n_runs), f"{wall:.1f}",
                         f"{60.0 * spec.n_runs / wall:.0f}"])
    print(table(["workers", "runs", "wall [s]", "runs / min"], rows))
    ratio = float(rows[1][3]) / float(rows[0][3])
    print(f"\n2 workers / 1 worker: {ratio:.2f}x; tables equal but for wall_time_s: "
          f"{tables[1] == tables[2]}")
    print(f"- load average at end: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
