"""Benchmark: a 10-million-row measured CSV is refused in little time and memory (issue 23).

    python benchmarks/bench_refuse_csv.py [--rows 10000000]

Writes two files of `--rows` data rows into a temporary folder: a realistic one (time, speed, voltage,
current: refused by its size) and a minimal one of two short columns (under the size limit: refused by
its line count). Each is read by `twin.lab.measured.read_measured` in a fresh process; prints the wall time
of the refusal, the process's peak resident memory (ru_maxrss, imports included) and the Python
allocations' peak during the call (tracemalloc). Target: under 2 s and under 200 MB.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time, tracemalloc
from twin.errors import TwinInputError
from twin.lab.measured import read_measured
tracemalloc.start()
t0 = time.perf_counter()
try:
    read_measured(sys.argv[1])
    refused = None
except TwinInputError as exc:
    refused = str(exc)
wall = time.perf_counter() - t0
peak_py = tracemalloc.get_traced_memory()[1]
print(json.dumps({"wall_s": wall, "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "python_peak_mb": peak_py / 1e6, "refused": refused}))
"""


def write(path: Path, rows: int, line: str, header: str) -> None:
    block = line * 100_000
    with path.open("w") as fh:
        fh.write(header)
        for _ in range(rows // 100_000):
            fh.write(block)
        fh.write(line * (rows % 100_000))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=10_000_000, help="data rows of each file (default 10 000 000)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        cases = {"realistic (size)": ("1234.5,45.67,330.12,12.345\n",
                                      "time_s,speed_kmh,battery_voltage_v,battery_current_a\n"),
                 "minimal (lines)": ("1,0\n", "time_s,speed_kmh\n")}
        for name, (line, header) in cases.items():
            path = Path(d) / "run.csv"
            write(path, args.rows, line, header)
            out = subprocess.run([sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, check=True)
            r = json.loads(out.stdout)
            print(f"{name:17s} {path.stat().st_size / 1e6:7.0f} MB: refused in {r['wall_s']:.3f} s, peak RSS "
                  f"{r['maxrss_mb']:.0f} MB (Python allocations {r['python_peak_mb']:.1f} MB): {r['refused']}")
            path.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
