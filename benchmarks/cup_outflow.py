"""How the water leaves each simulator's cup as it tilts, without arm or face: the cup turned about its lip.

    PYTHONPATH=. python benchmarks/cup_outflow.py --sim ours --seeds 5 > ours.jsonl
    AG_SRC=/path/to/assistive-gym ../agvenv/bin/python benchmarks/cup_outflow.py --sim reference --seeds 5 > ref.jsonl
    PYTHONPATH=. python benchmarks/cup_outflow.py --summarize ours.jsonl ref.jsonl

(the reference's Python: ``benchmarks/reference_sim.py``). Each seed: the Drinking env's reset (Sawyer, its water
settled in its cup in its robot's grip); then the cup is taken from the robot and held by a fixed constraint to
the world at the same pose, the water made to collide with the cup and itself only, and the cup turned about its
lip (the rim's point towards -y, where the person sits) by ``--rate`` degrees per env step (the env's sub-steps,
the constraint's goal moved before each, the env's own gravity) up to ``MAX_TILT``, then held there. The
lip pour (``drinking_fidelity.py``) tilts 1° per step, as the default here. Printed: one JSON line per seed with
the tilt (degrees from upright) and the particles left in the cup (below its rim plane and within 5 cm of its
axis) at every step; ``--summarize`` gives, per simulator, the tilt at which 10 %, 50 % and 90 % of the water
had left (means ± s.e.m. over the seeds) and the water left at 90°, 95°, 100° and 110°. ``--heading`` turns
the cup towards another direction (degrees about the vertical from the person's), so that other pieces of a
meshed cup lie underneath.
"""
from __future__ import annotations

import json
import time
from typing import Any, Callable

import numpy as np
import pybullet as p

# benchmarks/ is on the path when run as a script
from drinking_fidelity import VARIANTS, ReferenceCupArm, json_rows, mean_sem, parse, side_by_side_parser
from humanaware_envs.bodies import tools
from humanaware_envs.tasks.delivery import cup_tilt
from humanaware_envs.world import FRAME_SKIP

MAX_TILT = 120.0  # degrees
SETTLE_STEPS = 5  # env steps held still on the world's constraint before the turn
HOLD_STEPS = 10  # env steps held at MAX_TILT
CUP_RADIUS = 0.05  # the in-cup check's radius (the reference's own in-cup rule uses 5 cm)
HOLD_FORCE = 1e4  # the world constraint's force: it moves the cup where it is told, water or not
WATER_GROUP, CUP_GROUP = 8, 16  # collision groups: water meets water and the cup, nothing else


class Rig:
    """A reset Drinking env's cup, water and stepping, in either simulator."""

    def __init__(self, client: int, cup: int, cup_pose: tuple[np.ndarray, np.ndarray], water: list[int],
                 step_once: Callable[[], None], frame_skip: int, close: Callable[[], None]) -> None:
        self.client, self.cup, self.water = client, cup, water
        self.pos, self.orn = cup_pose  # the cup's base pose in our body convention (axis +z)
        self.step_once, self.frame_skip, self.close = step_once, frame_skip, close
        self.to_base = p.multiplyTransforms(*p.invertTransform(*cup_pose), *p.getBasePositionAndOrientation(
            cup, physicsClientId=client))  # our convention -> the cup body's own base frame

    def left_in_cup(self, pos: np.ndarray, orn: np.ndarray) -> int:
        """Particles below the rim plane and within ``CUP_RADIUS`` of the axis, for the cup at (pos, orn)."""
        rotation = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        points = np.array([p.getBasePositionAndOrientation(w, physicsClientId=self.client)[0] for w in self.water])
        local = (points - pos) @ rotation
        return int(((local[:, 2] < tools.CUP_RIM_Z) & (np.hypot(local[:, 0], local[:, 1]) < CUP_RADIUS)).sum())


def ours_rig(seed: int, variant: str = "faithful") -> Rig:
    env = VARIANTS[variant](robot="sawyer", impairment="none", terminate_on_success=False)
    env.reset(seed=seed)
    water = [int(b) for b in env.particles.ids[env.particles.live]]
    return Rig(env.client, env.tool, env.tool_pose(), water, env.world.step_once, FRAME_SKIP, env.close)


def reference_rig(seed: int) -> Rig:
    import reference_sim

    env = reference_sim.make_env("drinking", "sawyer", gender="random", seed=seed)
    return Rig(env.id, env.tool.body, ReferenceCupArm(env).cup_pose(), [w.body for w in env.waters],
               lambda: p.stepSimulation(physicsClientId=env.id), env.frame_skip, env.close)


def take_cup(rig: Rig) -> int:
    """Remove the constraints that hold the cup; hold it to the world where it is; isolate cup and water."""
    c = rig.client
    uids = [p.getConstraintUniqueId(i, physicsClientId=c) for i in range(p.getNumConstraints(physicsClientId=c))]
    for uid in uids:
        if p.getConstraintInfo(uid, physicsClientId=c)[2] == rig.cup:
            p.removeConstraint(uid, physicsClientId=c)
    base_pos, base_orn = p.getBasePositionAndOrientation(rig.cup, physicsClientId=c)
    hold = p.createConstraint(rig.cup, -1, -1, -1, p.JOINT_FIXED, (0, 0, 0), (0, 0, 0), base_pos,
                              childFrameOrientation=base_orn, physicsClientId=c)
    p.changeConstraint(hold, maxForce=HOLD_FORCE, physicsClientId=c)
    for link in range(-1, p.getNumJoints(rig.cup, physicsClientId=c)):
        p.setCollisionFilterGroupMask(rig.cup, link, CUP_GROUP, WATER_GROUP, physicsClientId=c)
    for body in rig.water:
        p.setCollisionFilterGroupMask(body, -1, WATER_GROUP, WATER_GROUP | CUP_GROUP, physicsClientId=c)
    return hold


def turn(rig: Rig, rate: float, heading: float = 0.0) -> dict[str, list[float]]:
    """Turn the cup about its lip at ``rate`` degrees per env step, towards the person (-y) or ``heading`` degrees
    from there about the vertical (other pieces of a meshed cup underneath); the tilt and water left at each step."""
    c = rig.client
    hold = take_cup(rig)
    towards = np.array([np.sin(np.deg2rad(heading)), -np.cos(np.deg2rad(heading)), 0.0])
    height, radius = tools.CUP_RIM["tapered"]  # the reference's rim (and ours since the straight top)
    lip = np.asarray(p.multiplyTransforms(rig.pos, rig.orn, height * np.array([0, 0, 1.0]) + radius * _in_body(
        rig.orn, towards), (0, 0, 0, 1))[0])
    axis = np.cross((0.0, 0.0, 1.0), towards)  # turning about it brings the cup's top towards `towards`
    start_tilt = _tilt(rig.orn)
    steps = SETTLE_STEPS + int(np.ceil(MAX_TILT / rate)) + HOLD_STEPS
    trace: dict[str, list[float]] = {"tilt": [], "left": []}
    for step in range(steps):
        for sub in range(rig.frame_skip):
            angle = np.deg2rad(np.clip((step - SETTLE_STEPS + (sub + 1) / rig.frame_skip) * rate, 0.0, MAX_TILT))
            turn_q = p.getQuaternionFromAxisAngle(axis.tolist(), float(angle))
            pos, orn = p.multiplyTransforms(lip, turn_q, rig.pos - lip, rig.orn)  # about the lip, at the start's
            base = p.multiplyTransforms(pos, orn, *rig.to_base)
            p.changeConstraint(hold, base[0], jointChildFrameOrientation=base[1], maxForce=HOLD_FORCE,
                               physicsClientId=c)
            rig.step_once()
        pos, orn = p.getBasePositionAndOrientation(rig.cup, physicsClientId=c)
        ours = p.multiplyTransforms(pos, orn, *p.invertTransform(*rig.to_base))
        trace["tilt"].append(round(_tilt(ours[1]), 2))
        trace["left"].append(rig.left_in_cup(np.asarray(ours[0]), np.asarray(ours[1])))
    trace["start_tilt"] = [round(start_tilt, 2)]
    return trace


def _in_body(orn: Any, world_direction: np.ndarray) -> np.ndarray:
    """``world_direction`` in the cup's rim plane, in its body frame, unit length."""
    rotation = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    local = rotation.T @ world_direction
    local[2] = 0.0
    return local / np.linalg.norm(local)


def _tilt(orn: Any) -> float:
    """Degrees between the cup's axis and the world's up."""
    return float(np.rad2deg(cup_tilt(orn)))


def crossing(tilts: list[float], left: list[int], share: float, total: int) -> float:
    """The first tilt at which at least ``share`` of the water had left (nan if it never did)."""
    for tilt, n in zip(tilts, left):
        if total - n >= share * total:
            return tilt
    return float("nan")


def summarize(paths: list[str]) -> None:
    """Per simulator: tilts at which 10/50/90 % had left, the water left at 90/95/100° (means ± s.e.m.)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in json_rows(paths):
        heading = f", heading {row['heading']:g}°" if row.get("heading") else ""
        groups.setdefault(f"{row['sim']} {row['rate']}°/step{heading}", []).append(row)
    for name, rows in groups.items():
        out: dict[str, Any] = {"group": name, "seeds": len(rows)}
        for share in (0.1, 0.5, 0.9):
            out[f"tilt_{round(share * 100)}pc_out"] = mean_sem(
                [crossing(r["tilt"], r["left"], share, r["water"]) for r in rows], digits=2)
        for angle in (90, 95, 100, 110):
            left = [next((n for t, n in zip(r["tilt"], r["left"]) if t >= angle), float("nan")) for r in rows]
            out[f"left_at_{angle}"] = mean_sem(left, digits=2)
        print(json.dumps(out))


def main() -> None:
    parser = side_by_side_parser(__doc__, seeds=6)
    parser.add_argument("--rate", type=float, default=1.0, help="degrees per env step")
    parser.add_argument("--heading", type=float, default=0.0,
                        help="turn the cup this many degrees about the vertical away from the person's direction")
    args = parse(parser)
    if args.summarize:
        return summarize(args.summarize)
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        cpu = time.process_time()
        rig = ours_rig(seed, args.variant) if args.sim == "ours" else reference_rig(seed)
        trace = turn(rig, args.rate, args.heading)
        rig.close()
        sim = f"ours {args.variant}" if args.sim == "ours" else "reference AG 1.0"
        heading = {"heading": args.heading} if args.heading else {}
        print(json.dumps({"sim": sim, "seed": seed, "rate": args.rate, **heading, "water": len(rig.water), **trace,
                          "cpu_s": round(time.process_time() - cpu, 1)}), flush=True)


if __name__ == "__main__":
    main()
