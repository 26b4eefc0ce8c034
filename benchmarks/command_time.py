"""Wall time and CPU time of a command and all its descendants (SubprocVecEnv workers included).

``python benchmarks/command_time.py LABEL CMD ...`` runs CMD (output discarded) and prints one line:
its exit code, wall seconds and the user + system CPU seconds of it and every descendant process, read
with psutil every 0.2 s (a forkserver's workers are not in the parent's ``RUSAGE_CHILDREN``).
"""
from __future__ import annotations

import subprocess
import sys
import time

import psutil


def run_timed(command: list[str], stdout=subprocess.DEVNULL) -> tuple[int, float, float, int]:
    """Run ``command``; return its exit code, wall seconds, CPU seconds of it and its descendants, and their count."""
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=stdout, stderr=subprocess.STDOUT if stdout is not subprocess.DEVNULL else stdout)
    root, cpu = psutil.Process(proc.pid), {}
    while proc.poll() is None:
        try:
            processes = [root, *root.children(recursive=True)]
        except psutil.Error:
            processes = []
        for process in processes:
            try:
                times = process.cpu_times()
                cpu[process.pid] = times.user + times.system
            except psutil.Error:
                pass
        time.sleep(0.2)
    return proc.returncode, time.perf_counter() - start, sum(cpu.values()), len(cpu)


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit("usage: python benchmarks/command_time.py LABEL CMD [ARG ...]")
    label, command = sys.argv[1], sys.argv[2:]
    code, wall, cpu, processes = run_timed(command)
    print(f"{label}: rc {code}, wall {wall:.1f} s, CPU {cpu:.1f} s over {processes} processes")


if __name__ == "__main__":
    main()
