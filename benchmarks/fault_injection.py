"""Kill a small training run many times at random moments, resume it each time, and check what survives.

    python benchmarks/fault_injection.py --kills 9 --timesteps 6000 --runs /tmp/faults

The run is ``sb3-humanaware train --algo ppo`` with the shipped two SubprocVecEnv workers and tiny rollouts
(200 steps). Kills cycle through SIGKILL to the main process, SIGINT to the process group (a terminal's Ctrl-C)
and SIGTERM to the process group (``timeout``, Slurm, systemd), each after a random delay. After each kill the
same command is started again. Printed: per kill, the steps reached (the last step count the run printed), the
checkpoint the next start resumed from and the steps lost; then whether the final model holds the budget, the
temporary files left, and the malformed lines of every CSV the run wrote (Monitor files and ``episodes.csv``).
"""
from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from sb3_humanaware.experiments.checkpoints import saved_steps
from sb3_humanaware.experiments.runs import final_model
from sb3_humanaware.experiments.runs import latest_checkpoint as run_checkpoint

KINDS = (("SIGKILL to the main process", signal.SIGKILL, False), ("SIGINT to the group", signal.SIGINT, True),
         ("SIGTERM to the group", signal.SIGTERM, True))
STEPS = re.compile(r"\|\s+total_timesteps\s+\|\s+(\d+)")


def command(runs: Path, timesteps: int, save_freq: int) -> list[str]:
    script = Path(sys.executable).with_name("sb3-humanaware")
    return [str(script), "train", "--algo", "ppo", "--timesteps", str(timesteps), "--runs", str(runs), "--no-progress",
            "--save-freq", str(save_freq), "--params", "n_steps:100", "batch_size:100", "n_epochs:1"]


def run_until_killed(argv: list[str], delay: float, signum: int, group: bool) -> tuple[int, int, str]:
    """Start ``argv``, send ``signum`` after ``delay`` seconds of training; (steps printed, return code, stderr)."""
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"})
    assert process.stdout is not None and process.stderr is not None
    reached, started = 0, None
    os.set_blocking(process.stdout.fileno(), False)
    while process.poll() is None:
        line = process.stdout.readline()
        if not line:
            time.sleep(0.05)
        elif match := STEPS.search(line):
            reached, started = int(match.group(1)), started or time.monotonic()
        if started is not None and time.monotonic() - started >= delay:
            (os.killpg if group else os.kill)(process.pid, signum)
            break
    os.set_blocking(process.stdout.fileno(), True)
    rest = process.stdout.read()
    reached = max([reached, *map(int, STEPS.findall(rest))])
    return reached, process.wait(timeout=300), process.stderr.read()


def malformed_csv_lines(folder: Path) -> list[str]:
    """Lines of the run's CSV files whose field count differs from their header's, or that hold a non-number."""
    bad = []
    for path in [*folder.rglob("*.monitor.csv"), *folder.rglob("episodes.csv")]:
        header: list[str] | None = None
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if line.startswith("#"):
                header = None
            elif header is None:
                header = line.split(",")
            elif len(line.split(",")) != len(header) or not all(_number(f) for f in line.split(",")):
                bad.append(f"{path.name}:{number}: {line[:80]}")
    return bad


def _number(field: str) -> bool:
    try:
        float(field)
    except ValueError:
        return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=9)
    parser.add_argument("--timesteps", type=int, default=6000)
    parser.add_argument("--save-freq", type=int, default=600)
    parser.add_argument("--runs", type=Path, default=Path("runs-faults"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    shutil.rmtree(args.runs, ignore_errors=True)
    rng = random.Random(args.seed)
    argv = command(args.runs, args.timesteps, args.save_freq)
    folder = args.runs / "ppo" / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0"
    rows, start = [], time.perf_counter()
    for kill in range(args.kills):
        name, signum, group = KINDS[kill % len(KINDS)]
        reached, rc, stderr = run_until_killed(argv, rng.uniform(0.5, 8.0), signum, group)
        checkpoint = run_checkpoint(folder)
        resumed = checkpoint[1] if checkpoint is not None else 0
        traceback = "Traceback" in stderr
        rows.append((kill + 1, name, reached, rc, resumed, max(reached - resumed, 0), traceback))
    done = subprocess.run(argv, capture_output=True, text=True, timeout=1800)
    model = final_model(folder)
    final = saved_steps(model) if model is not None else 0
    print("| kill | how | steps reached | exit code | next start resumes at | steps lost | traceback |")
    print("|---|---|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(str(cell) for cell in row) + " |")
    leftovers = [str(p) for p in folder.rglob("*.tmp*")]
    lost = [row[5] for row in rows]
    print(f"\n{len(rows)} kills; the final start exited {done.returncode}; final model at {final} steps "
          f"(budget {args.timesteps}); steps lost per kill: max {max(lost)}, mean {sum(lost) / len(lost):.0f} "
          f"(checkpoint interval {args.save_freq}); temporary files left: {leftovers or 'none'}; malformed CSV lines: "
          f"{malformed_csv_lines(folder) or 'none'}; {time.perf_counter() - start:.0f} s wall")


if __name__ == "__main__":
    main()
