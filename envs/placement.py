"""Robot base placement: Assistive Gym's reachability-scored search, and a pool of its results.

Assistive Gym samples 50 base poses at every reset (more while none is valid) and keeps the one from which
the most task goals are reachable by IK (ties broken by a joint-limit-weighted
kinematic isotropy, JLWKI), rejecting poses in collision.  That search costs
0.7–2.9 s per reset.  Here the same search is run offline for many episodes and
its results (base pose and arm configuration) are stored per task, robot and
gender in ``data/placements.npz``; a reset draws one of them and only refines the
arm by IK toward the episode's noisy start target.  ``placement="search"``
runs the search live instead.

Rebuild the pool with ``python -m humanaware_envs.placement``.
"""
from __future__ import annotations

import argparse
import functools
import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

if TYPE_CHECKING:
    from humanaware_envs.tasks.base import AssistiveEnv

POOL_FILE = Path(__file__).with_name("data") / "placements.npz"
SEARCH_ORIGIN = np.array([-0.85, -0.4, 0.0])
CANDIDATES = 50
WHEELCHAIR_RESTARTS = 100
REACH_TOLERANCE = 0.03
JLWKI_PHI, JLWKI_LAMBDA = 0.5, 0.05


@dataclass(frozen=True)
class Placement:
    base_position: np.ndarray
    base_orientation: np.ndarray
    arm_angles: np.ndarray

    def as_row(self) -> np.ndarray:
        yaw = p.getEulerFromQuaternion(self.base_orientation)[2]
        return np.concatenate([self.base_position, [yaw], self.arm_angles])

    @classmethod
    def from_row(cls, row: np.ndarray) -> "Placement":
        orn = np.array(p.getQuaternionFromEuler((0.0, 0.0, float(row[3]))))
        return cls(np.asarray(row[:3]), orn, np.asarray(row[4:]))


def pool_key(task: str, robot: str, gender: str) -> str:
    return f"{task}-{robot}-{gender}"


def load_pool(path: Path) -> dict[str, np.ndarray]:
    """A pool file's rows per task × robot × gender key."""
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


@functools.lru_cache(maxsize=1)
def _load_pool() -> dict[str, np.ndarray]:
    return load_pool(POOL_FILE) if POOL_FILE.exists() else {}


def pool_digest(path: Path = POOL_FILE) -> str:
    """A short fingerprint of a whole placement pool file (default: the shipped one)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.exists() else "none"


def starts_digest(task: str, robot: str, pool: dict[str, np.ndarray] | None = None) -> str:
    """A short fingerprint of the pool rows one task and robot draw their starts from (both genders; "none"
    marks a gender searched live), in ``pool`` (default: the shipped one). Runs record it, so that none
    resumes on other starts, while a rebuild that leaves these rows as they were lets them go on."""
    pool = _load_pool() if pool is None else pool
    digest = hashlib.sha256()
    for gender in ("male", "female"):
        key = pool_key(task, robot, gender)
        rows = pool.get(key)
        digest.update(key.encode())
        digest.update(b"none" if rows is None or len(rows) == 0 else np.ascontiguousarray(rows, np.float64).tobytes())
    return digest.hexdigest()[:16]


def placement_for(env: "AssistiveEnv", rng: np.random.Generator, search: bool = False) -> Placement:
    """A base placement for the env's current person: from the pool, or searched live."""
    rows = _load_pool().get(pool_key(env.task, env.robot_name, env.human.gender))
    if search or rows is None or len(rows) == 0:
        return search_placement(env, rng)
    return draw(rows, rng)


def draw(rows: np.ndarray, rng: np.random.Generator) -> Placement:
    """One of the rows, uniformly: how an episode takes its start from the pool."""
    return Placement.from_row(rows[rng.integers(len(rows))])


def jlwki(jacobian: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Joint-limit-weighted kinematic isotropy of a 6×n Jacobian at configuration ``q``."""
    r = np.maximum((upper - lower) / 2.0, 1e-9)
    exponent = (r - np.abs(r - q + lower)) / (JLWKI_LAMBDA * r) + 1.0
    w = np.maximum(1.0 - JLWKI_PHI ** exponent, 0.001)
    m = jacobian @ np.diag(w) @ jacobian.T
    det = max(np.linalg.det(m), 0.0)
    return float(det ** (1.0 / 6.0) / (np.trace(m) / 6.0))


def _reached(env: "AssistiveEnv", pos: np.ndarray, orn: np.ndarray | None) -> bool:
    ee_pos, ee_orn = env.robot.ee_pose()
    if np.linalg.norm(ee_pos - pos) >= REACH_TOLERANCE:
        return False
    if orn is None:
        return True
    return min(np.linalg.norm(ee_orn - orn), np.linalg.norm(ee_orn + orn)) < REACH_TOLERANCE


def _solve(env: "AssistiveEnv", rng: np.random.Generator, pos: np.ndarray, orn: np.ndarray | None) -> tuple[np.ndarray, bool]:
    """One IK attempt from the arm's current configuration towards a random rest pose; the arm stays there."""
    robot = env.robot
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    q = robot.ik(pos, orn, rest=rng.uniform(lower, upper))
    robot.set_arm(q)
    return q, _reached(env, pos, orn)


def _solve_from_random(env: "AssistiveEnv", rng: np.random.Generator, pos: np.ndarray, orn: np.ndarray | None) -> tuple[np.ndarray, bool]:
    """A random restart: :func:`_solve` from a configuration drawn inside the joint limits."""
    robot = env.robot
    robot.set_arm(rng.uniform(np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)))
    return _solve(env, rng, pos, orn)


def home_angles(env: "AssistiveEnv") -> np.ndarray:
    """The task arm before each candidate's IK: its spec's home pose (Assistive Gym's ``reset_joints``), else zeros."""
    home = env.robot.spec.arms[env.robot.side].home_pose
    return np.asarray(home if home is not None else np.zeros(len(env.robot.arm_joints)), float)


def _in_collision(env: "AssistiveEnv") -> bool:
    """Robot or tool touching the person or furniture (links the env exempts aside)."""
    env._place_tool()
    c = env.client
    for obstacle in env.obstacles + [env.human.body]:
        if p.getClosestPoints(env.tool, obstacle, 0.0, physicsClientId=c):
            return True
        first_link = env.exempt_robot_links.get(obstacle, -1)
        if any(pt[3] >= first_link for pt in p.getClosestPoints(env.robot.body, obstacle, 0.0, physicsClientId=c)):
            return True
    return False


def search_placement(env: "AssistiveEnv", rng: np.random.Generator, candidates: int = CANDIDATES,
                     max_candidates: int | None = None) -> Placement:
    """Assistive Gym's scored base-pose search (or the wheelchair mount for Jaco).

    Scores ``candidates`` random base poses and, as ``position_robot_toc``, goes on sampling while
    none is valid (all start goals reached, no collision); after ``max_candidates`` (10 × ``candidates``
    by default) it keeps the first one, with a warning, where the reference would loop for ever.
    """
    max_candidates = 10 * candidates if max_candidates is None else max_candidates
    robot = env.robot
    arm = robot.spec.arms[robot.side]
    start_goals, extra_goals = env.placement_goals()
    if arm.wheelchair_mounted[env.task]:
        return _wheelchair_mount(env, rng, start_goals[0])
    best: tuple[tuple[int, float], Placement] | None = None
    fallback: Placement | None = None
    tried = 0
    while tried < candidates or (best is None and tried < max_candidates):
        tried += 1
        pos = SEARCH_ORIGIN + np.asarray(arm.toc_base_offset[env.task]) + [rng.uniform(-0.5, 0), rng.uniform(-0.5, 0.5), 0]
        orn = np.array(p.getQuaternionFromEuler((0, 0, rng.uniform(-np.pi / 6, np.pi / 6))))
        robot.set_base_pose(pos, orn)
        robot.prepare()
        robot.set_arm(home_angles(env))
        # Each goal's IK starts where the previous one left the arm, as in Assistive Gym: the
        # mouth must be reachable from the start configuration, not just from somewhere.
        solutions = [_solve(env, rng, g_pos, g_orn) for g_pos, g_orn in start_goals]
        q_first = solutions[0][0]
        if fallback is None:
            fallback = Placement(pos, orn, q_first)
        if not all(ok for _, ok in solutions):
            continue
        solutions += [_solve(env, rng, g_pos, g_orn) for g_pos, g_orn in extra_goals]
        robot.set_arm(q_first)
        if _in_collision(env):
            continue
        reached = [q for q, ok in solutions if ok]
        score = (len(reached), sum(jlwki(robot.jacobian(q), q, robot.lower, robot.upper) for q in reached))
        if best is None or score > best[0]:
            best = (score, Placement(pos, orn, q_first))
    if best is not None:
        return best[1]
    warnings.warn(f"no valid base placement for {env.task} {env.robot_name} in {tried} candidates "
                  "(start goals unreachable or in collision); keeping the first candidate", RuntimeWarning, stacklevel=2)
    assert fallback is not None
    return fallback


def _wheelchair_mount(env: "AssistiveEnv", rng: np.random.Generator, goal: tuple[np.ndarray, np.ndarray | None]) -> Placement:
    """Jaco on the wheelchair: fixed mount, arm from IK with random restarts."""
    robot = env.robot
    arm = robot.spec.arms[robot.side]
    pos = np.asarray(env.wheelchair_position) + np.asarray(arm.wheelchair_mount_offset)
    orn = np.array(p.getQuaternionFromEuler((0, 0, arm.wheelchair_mount_yaw)))
    robot.set_base_pose(pos, orn)
    robot.prepare()
    q_best = None
    for _ in range(WHEELCHAIR_RESTARTS):
        q, ok = _solve_from_random(env, rng, *goal)
        q_best = q if q_best is None else q_best
        if ok and not _in_collision(env):
            return Placement(pos, orn, q)
    return Placement(pos, orn, q_best)


def build_pool(per_gender: int, seed: int, tasks: list[str], robots: list[str]) -> dict[str, np.ndarray]:
    """Run the live search for ``per_gender`` episodes of every task × robot × gender."""
    import gymnasium as gym

    from humanaware_envs.registration import env_id

    pool: dict[str, np.ndarray] = {}
    for task in tasks:
        for robot in robots:
            for gender in ("male", "female"):
                env = gym.make(env_id(task, robot), gender=gender, placement="search").unwrapped
                rows = []
                for i in range(per_gender):
                    env.reset(seed=seed + i)
                    base_pos, base_orn = p.getBasePositionAndOrientation(env.robot.body, physicsClientId=env.client)
                    rows.append(Placement(np.asarray(base_pos), np.asarray(base_orn), env.robot.arm_angles()).as_row())
                env.close()
                pool[pool_key(task, robot, gender)] = np.asarray(rows, dtype=np.float64)
                print(f"{pool_key(task, robot, gender)}: {per_gender} placements", flush=True)
    return pool


def changed_rows(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per key of ``new``: the indices of its rows that differ from ``old``'s (all of them where ``old`` has
    none or another number)."""
    changed = {}
    for key, rows in new.items():
        before = old.get(key)
        if before is None or before.shape != rows.shape:
            changed[key] = np.arange(len(rows))
        else:
            changed[key] = np.flatnonzero(np.any(before != rows, axis=1))
    return changed


def main() -> None:
    from humanaware_envs.registration import ROBOTS, TASK_ENTRY_POINTS

    parser = argparse.ArgumentParser(description="Precompute the robot base placement pool.")
    parser.add_argument("--per-gender", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tasks", nargs="+", default=list(TASK_ENTRY_POINTS), choices=list(TASK_ENTRY_POINTS))
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--out", type=Path, default=POOL_FILE,
                        help="npz file; entries of other tasks/robots already in it are kept")
    args = parser.parse_args()
    pool = build_pool(args.per_gender, args.seed, args.tasks, args.robots)
    if args.out.exists():
        previous = load_pool(args.out)
        for key, changed in changed_rows(previous, pool).items():
            print(f"{key}: {len(changed)} of {len(pool[key])} rows differ from {args.out}")
        pool = {**previous, **pool}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.stem + ".partial.npz")
    np.savez_compressed(tmp, **pool)
    tmp.replace(args.out)


if __name__ == "__main__":
    main()
