"""A rebuilt placement pool against the one it replaces: which rows changed, and what the change does.

``python benchmarks/pool_rebuild.py OLD.npz [--new envs/data/placements.npz] [--seeds 20]`` prints, per
task × robot × gender, how many rows differ, and the envs whose starts fingerprint (the one runs record)
changed. Then, for every env and gender with changed rows, it runs ``fidelity.py``'s paired comparison
(the scripted robot, 200-step episodes, the same seeds on both sides) with every episode's start drawn from
the changed rows only: their old versions in the baseline, their new ones in the candidate, the same row on
the same seed. Rows that did not change are the same bytes in both pools, so they need no comparison.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from humanaware_envs.placement import POOL_FILE, changed_rows, draw, load_pool, pool_key, starts_digest
from humanaware_envs.registration import ROBOTS, TASK_ENTRY_POINTS, env_id
from humanaware_envs.tasks.base import AssistiveEnv

sys.path.insert(0, str(Path(__file__).parent))
from fidelity import Lever, Setup, Version, compare, table  # noqa: E402


def _draw_from(rows: np.ndarray) -> Setup:
    """Have the env draw its starts from these rows, as ``placement_for`` draws from the pool."""
    def setup(env: AssistiveEnv) -> None:
        env._draw_placement = lambda rng: draw(rows, rng)
    return setup


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old", type=Path, help="the pool replaced (e.g. `git show <commit>:envs/data/placements.npz`)")
    parser.add_argument("--new", type=Path, default=POOL_FILE, help="the rebuilt pool (default: the shipped one)")
    parser.add_argument("--seeds", type=int, default=20, help="paired seeds per env and gender with changed rows")
    args = parser.parse_args()
    old, new = load_pool(args.old), load_pool(args.new)
    changed = changed_rows(old, new)
    print("| task × robot × gender | rows | changed |\n|---|---|---|")
    for key, rows in changed.items():
        print(f"| {key} | {len(new[key])} | {len(rows)} |")
    changed_envs = [(task, robot) for task in TASK_ENTRY_POINTS for robot in ROBOTS
                    if starts_digest(task, robot, old) != starts_digest(task, robot, new)]
    print(f"\nStarts fingerprints changed: {[env_id(t, r) for t, r in changed_envs] or 'none'}\n")
    for task, robot in changed_envs:
        for gender in ("male", "female"):
            key = pool_key(task, robot, gender)
            rows = changed[key]
            if len(rows) == 0:
                continue
            if key not in old or old[key].shape != new[key].shape:
                print(f"### {key}: not paired (the old pool has {len(old.get(key, []))} rows, the new {len(new[key])})\n")
                continue
            lever = Lever(f"{key}: its {len(rows)} changed rows, old against new", (env_id(task, robot),),
                          Version(kwargs={"gender": gender}, setup=_draw_from(old[key][rows])),
                          Version(kwargs={"gender": gender}, setup=_draw_from(new[key][rows])))
            text, _ = table(compare(lever, env_id(task, robot), args.seeds))
            print(f"### {lever.description} (rows {rows.tolist()})\n\n{text}\n", flush=True)


if __name__ == "__main__":
    main()
