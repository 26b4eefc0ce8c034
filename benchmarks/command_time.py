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


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit("usage: python benchmarks/command_time.py LABEL CMD [ARG ...]")
    label, command = sys.argv[1], sys.argv[2:]
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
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
    wall = time.perf_counter() - start
    print(f"{label}: rc {proc.returncode}, wall {wall:.1f} s, CPU {sum(cpu.values()):.1f} s over {len(cpu)} processes")


if __name__ == "__main__":
    main()
