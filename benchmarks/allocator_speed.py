"""The three rows of ``tdmpc_speed.py`` with glibc's allocator defaults and with sb3-boos's settings, in turn.

Usage: ``python benchmarks/allocator_speed.py [--pairs 3] [--precision bf16] [--threads 1] [--clock cpu]``. Runs
``benchmarks/tdmpc_speed.py`` ``--pairs`` times with ``SB3_BOOS_TUNE_ALLOCATOR=0`` and ``=1`` alternately (pairing keeps
the comparison fair while the machine's speed drifts), and prints the median of each row, the ratio default/tuned,
and each setting's minor page faults and peak memory (the kernel's accounting of each finished process).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

from sb3_boos.allocator import OPT_OUT_VARIABLE

SPEED_SCRIPT = Path(__file__).with_name("tdmpc_speed.py")
ROW = re.compile(r"^\| (?P<what>[^|]+) \| [\d,]+ ms \| (?P<ms>[\d,]+) ms \|")
SETTINGS = {"glibc defaults": "0", "sb3-boos allocator": "1"}


def run_once(tune: str, args: argparse.Namespace) -> tuple[dict[str, float], int, int]:
    """One ``tdmpc_speed.py`` process: ``({row: ms}, minor page faults, peak memory in KiB)``."""
    command = [sys.executable, str(SPEED_SCRIPT), "--precision", args.precision, "--threads", str(args.threads),
               "--clock", args.clock, "--repeats", str(args.repeats)]  # fmt: skip
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env={**os.environ, OPT_OUT_VARIABLE: tune})
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(command)} failed (exit {os.waitstatus_to_exitcode(status)}):\n{output}")
    rows = {m["what"]: float(m["ms"].replace(",", "")) for m in map(ROW.match, output.splitlines()) if m}
    return rows, usage.ru_minflt, usage.ru_maxrss


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--precision", default="bf16")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--clock", default="cpu", choices=("wall", "cpu"))
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.pairs < 1:
        parser.error(f"--pairs must be >= 1, got {args.pairs}")
    results: dict[str, list[tuple[dict[str, float], int, int]]] = {name: [] for name in SETTINGS}
    for _ in range(args.pairs):
        for name, tune in SETTINGS.items():
            results[name].append(run_once(tune, args))
    default, tuned = (results[name] for name in SETTINGS)
    print(f"{args.pairs} pairs, precision {args.precision}, {args.threads} thread(s), {args.clock} clock, median ms per call")
    print("| what | glibc defaults | sb3-boos allocator | ratio |\n| --- | --- | --- | --- |")
    for what in default[0][0]:
        before = statistics.median(rows[what] for rows, _, _ in default)
        after = statistics.median(rows[what] for rows, _, _ in tuned)
        print(f"| {what} | {before:,.0f} ms | {after:,.0f} ms | {before / after:.2f}x |")
    for name, runs in results.items():
        faults = statistics.median(f for _, f, _ in runs)
        peak = max(p for _, _, p in runs) / 2**20
        print(f"{name}: {faults:,.0f} minor page faults per process (median), peak memory {peak:.2f} GiB")


if __name__ == "__main__":
    main()
