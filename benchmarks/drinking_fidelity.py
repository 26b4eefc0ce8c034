"""Drinking against the reference: the lip pour (``humanaware_envs.scripted.LipPour``) on the same seeds.

    PYTHONPATH=. python benchmarks/drinking_fidelity.py --sim ours --variant faithful --seeds 6
    PYTHONPATH=. python benchmarks/drinking_fidelity.py --sim ours --variant before --seeds 6
    AG_SRC=/path/to/assistive-gym PYTHONPATH=. ../agvenv/bin/python benchmarks/drinking_fidelity.py --sim reference --seeds 6

(the reference's Python: ``benchmarks/reference_sim.py``). Each seed is one 200-step episode (no early
end at success), impairment none, gender drawn as the env draws it, the person still. Printed: one JSON
line per episode (water delivered to the mouth, spilled, success, task reward without preferences,
episode sums of the five preference features) and a summary line (means ± s.e.m. over the seeds).

Variants of ours: ``faithful`` is today's DrinkingEnv (tapered cup, the reference's grip and tilt
frame, the face that puts the mouth target just inside it); ``before`` is Drinking before that change
(straight cup, cup 6 cm ahead of the end effector and spun 90°, default face, the tilt term in the
wrong frame); ``cone`` is today's with the former tapered cup (one cone, no straight top); ``rigid_water`` is
today's with ``water="rigid_when_settled"`` (water at rest in a near-upright cup held rigid in it). The two simulators' seeds draw different starts: the comparison is of distributions.
"""
from __future__ import annotations

import argparse
import json
import time
from functools import partial
from typing import Any, Callable, Iterator

import numpy as np
import pybullet as p
from humanaware_envs.bodies import human as human_body
from humanaware_envs.bodies import tools
from humanaware_envs.preferences import PREFERENCE_FEATURES
from humanaware_envs.registration import EPISODE_STEPS
from humanaware_envs.scripted import LipPour, ScriptedDrinker
from humanaware_envs.tasks.base import ACTION_SCALE, AssistiveEnv
from humanaware_envs.tasks.delivery import DrinkingEnv
from humanaware_envs.world import FRAME_SKIP

REFERENCE_JOINT_SPEED = 4 * 5 * 0.005 * ACTION_SCALE  # sub-steps × frames × gain × 0.25: radians per step at |a| 1
BEFORE_CUP_REACH = 0.06  # the former grip: the cup's axis this far ahead of the end effector


class DrinkingBefore(DrinkingEnv):
    """Drinking as it was before it was made faithful (for paired comparisons)."""

    cup_profile = "straight"
    tool_name = "straight cup"
    tool_reach = BEFORE_CUP_REACH

    def _human_face(self, gender: str) -> None:
        return None

    def _tool_pose_offset(self) -> tuple[np.ndarray, np.ndarray]:
        return AssistiveEnv._tool_pose_offset(self)

    def _extra_reward(self) -> float:
        """The former tilt term: roll of our body ∘ Rx(π/2) against π/2 (our body, not the reference mesh)."""
        _, frame = p.multiplyTransforms((0, 0, 0), self.tool_orientation, (0, 0, 0),
                                        p.getQuaternionFromEuler((np.pi / 2, 0, 0)))
        return -self.tilt_weight * abs(p.getEulerFromQuaternion(frame)[0] - np.pi / 2)


class DrinkingCone(DrinkingEnv):
    """Drinking with the former tapered cup: one cone from floor to rim, without the reference's straight top."""

    cup_profile = "cone"


class DrinkingNoNose(DrinkingEnv):
    """Drinking with the face before its nose: the lips and upper face spheres only."""

    def _human_face(self, gender: str) -> human_body.Face:
        return super()._human_face(gender)[:2]


VARIANTS: dict[str, Callable[..., DrinkingEnv]] = {
    "faithful": DrinkingEnv, "before": DrinkingBefore, "cone": DrinkingCone, "no_nose": DrinkingNoNose,
    "rigid_water": partial(DrinkingEnv, water="rigid_when_settled"),  # the faster water model (issue 32 item 4)
}


def random_arm(env: DrinkingEnv, seed: int) -> Callable[[], dict[str, np.ndarray]]:
    """Uniform random robot actions in [-1, 1] from ``seed``, the person still: the cup moved erratically."""
    rng = np.random.default_rng(seed)
    return lambda: {"robot": rng.uniform(-1.0, 1.0, 7), "human": np.zeros(env.action_space["human"].shape)}


def without_person_contact(client: int, person: int, bodies: list[int]) -> None:
    """Make ``bodies`` (the cup and its water), every link of each, pass through every link of the person."""
    for link in range(-1, p.getNumJoints(person, physicsClientId=client)):
        for body in bodies:
            for body_link in range(-1, p.getNumJoints(body, physicsClientId=client)):
                p.setCollisionFilterPair(person, body, link, body_link, 0, physicsClientId=client)


def ours_episode(env: DrinkingEnv, seed: int, policy: str = "lip", person_contact: bool = True) -> dict[str, Any]:
    """One episode of ours (the lip pour, or random arm actions): its statistics, env CPU seconds and CPU ms per
    stepSimulation. ``person_contact=False``: the cup and the water pass through the person."""
    from env_speed import PhysicsClock  # benchmarks/ is on the path; it needs SB3, absent from the reference's venv

    cpu = time.process_time()
    env.reset(seed=seed)
    if not person_contact:
        without_person_contact(env.client, env.human.body, [env.tool, *map(int, env.particles.ids)])
    drinker = ScriptedDrinker(env) if policy == "lip" else random_arm(env, seed)
    task_reward, features, info = 0.0, np.zeros(len(PREFERENCE_FEATURES)), {}
    with PhysicsClock() as clock:  # the episode's stepSimulation calls: FRAME_SKIP per step
        for _ in range(EPISODE_STEPS):
            _, reward, _, _, info = env.step(drinker())
            task_reward += reward
            features += info["preference_features"]
    water = env.particles
    row = _row(seed, info["gender"], water.in_mouth, water.count - water.in_mouth - int(water.live.sum()),
               bool(info["success"]), task_reward, features, time.process_time() - cpu)
    row["physics_ms_per_step_sim"] = round(1e3 * clock.seconds / (FRAME_SKIP * EPISODE_STEPS), 2)
    return row


def _row(seed: int, gender: str, delivered: int, spilled: int, success: bool, task_reward: float,
         features: np.ndarray, cpu: float) -> dict[str, Any]:
    return {"seed": seed, "gender": gender, "delivered": int(delivered), "spilled": int(spilled),
            "success": bool(success), "task_reward": float(task_reward),
            **{f"feature/{n}": float(v) for n, v in zip(PREFERENCE_FEATURES, features)}, "cpu_s": round(cpu, 1)}


class ReferenceCupArm:
    """``CupArm`` of a reference Drinking env (Assistive Gym 1.0), in our cup convention."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.robot = env.robot
        self.task_orientation = np.asarray(env.get_quaternion(env.robot.toc_ee_orient_rpy["drinking"]))
        self.joint_speed = REFERENCE_JOINT_SPEED

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos, orn = self.robot.get_pos_orient(self.robot.right_end_effector)
        return np.asarray(pos), np.asarray(orn)

    def cup_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos, mesh = self.env.tool.get_base_pos_orient()
        orn = p.multiplyTransforms((0, 0, 0), mesh, (0, 0, 0), tools.UPSTREAM_TO_BODY["cup"])[1]
        return np.asarray(pos), np.asarray(orn)

    def mouth(self) -> np.ndarray:
        return np.asarray(self.env.target_pos)

    def arm_angles(self) -> np.ndarray:
        return np.asarray(self.robot.get_joint_angles(self.robot.right_arm_joint_indices))

    def ik(self, pos: np.ndarray, orn: np.ndarray, rest: np.ndarray) -> np.ndarray:
        return np.asarray(self.robot.ik(self.robot.right_end_effector, pos, orn, self.robot.right_arm_ik_indices,
                                        max_iterations=100, use_current_as_rest=True))


def reference_episode(robot: str, seed: int, person_contact: bool = True, person: str = "static") -> dict[str, Any]:
    """One lip-pour episode of the reference; preference features read from its ``human_preferences``.
    ``person``: the reference's robot-only env (``static``) or its co-optimisation env (``controllable``, the
    person's head driven by zero actions, as ours is in the lip pour)."""
    import reference_sim  # benchmarks/ is on the path when run as a script

    cpu = time.process_time()
    env = reference_sim.make_env("drinking", robot, gender="random", seed=seed, person=person)
    still = np.zeros(len(env.human.controllable_joint_indices), dtype=np.float32)
    if not person_contact:
        without_person_contact(env.id, env.human.body, [env.tool.body, *(w.body for w in env.waters)])
    pour = LipPour(ReferenceCupArm(env), tools.CUP_RIM["tapered"])  # the reference rim: z 0.1275, r ≈ 0.044
    keys = ("reward_velocity", "reward_force_nontarget", "reward_high_target_forces", "reward_food_hit_human",
            "reward_food_velocities")
    task_reward, features, info = 0.0, np.zeros(len(keys)), {}
    for _ in range(EPISODE_STEPS):
        action = pour().astype(np.float32)
        both = {"robot": action, "human": still} if env.human.controllable else action
        (_, reward, _, info), seen = reference_sim.locals_at_return(
            [type(env).human_preferences, type(env).step], lambda: env.step(both))
        if env.human.controllable:
            reward, info = reward["robot"], info["robot"]
        task_reward += float(reward) - float(seen["step"]["preferences_score"])
        features += [float(seen["human_preferences"][k]) for k in keys]
    delivered = int(env.task_success)
    spilled = env.total_water_count - delivered - len(env.waters)
    row = _row(seed, env.human.gender, delivered, spilled, bool(info["task_success"]), task_reward, features,
               time.process_time() - cpu)
    env.close()
    return row


def mean_sem(values: list[float], digits: int = 3) -> list[float | None]:
    """[mean, standard error of the mean] of ``values``, rounded (no error for a single value)."""
    x = np.asarray(values, dtype=float)
    sem = round(float(x.std(ddof=1) / np.sqrt(len(x))), digits) if len(x) > 1 else None
    return [round(float(x.mean()), digits), sem]


def json_rows(paths: list[str]) -> Iterator[dict[str, Any]]:
    """The rows of files of JSON lines (blank lines skipped)."""
    for path in paths:
        with open(path) as lines:
            yield from map(json.loads, filter(str.strip, lines))


def summary(rows: list[dict[str, Any]], total: int = 64) -> dict[str, Any]:
    """Means ± s.e.m. over the episodes, the water still in play at the end (neither delivered nor spilled), and
    the delivered share of the water."""
    keys = [k for k in rows[0] if k not in ("seed", "gender", "success")]
    out = {k: mean_sem([r[k] for r in rows]) for k in keys}
    out["in_play"] = mean_sem([total - r["delivered"] - r["spilled"] for r in rows])
    out["delivered_share"] = [round(v / total, 3) if v is not None else None for v in out["delivered"]]
    out["successes"] = f"{sum(r['success'] for r in rows)} of {len(rows)}"
    return {"summary": True, **out}


def summarize(paths: list[str]) -> None:
    """Per simulator and variant, the summary of the episodes in ``paths`` (this script's JSON lines), and each of
    our variants' delivered water against each reference's with Welch's 95 % interval (distributions: other
    starts)."""
    from sb3_humanaware.experiments.results import welch  # our venv only (the reference's has no SB3)

    groups: dict[str, list[dict[str, Any]]] = {}
    for row in json_rows(paths):
        if not row.get("summary"):
            groups.setdefault(f"{row.pop('sim')} {row.pop('variant')}", []).append(row)
    for name, rows in groups.items():
        seeds = sorted(r["seed"] for r in rows)
        if len(set(seeds)) != len(seeds):
            raise SystemExit(f"{name}: seeds {seeds} repeat; give each episode once")
        print(json.dumps({"group": name, "seeds": f"{seeds[0]}-{seeds[-1]} ({len(seeds)})", **summary(rows)}))
    references = {name: rows for name, rows in groups.items() if name.startswith("reference")}
    for reference, theirs in references.items():
        for name, rows in groups.items():
            if name not in references:
                difference, half = welch([r["delivered"] for r in theirs], [r["delivered"] for r in rows])
                print(json.dumps({"delivered of": name, "minus": reference, "difference": round(difference, 2),
                                  "welch_95": round(half, 2)}))


def side_by_side_parser(description: str, seeds: int) -> argparse.ArgumentParser:
    """The options of a script that runs either simulator: ``--summarize``, ``--sim``, ``--variant``, ``--seeds``,
    ``--first-seed`` (``parse`` checks that ``--sim`` is there unless ``--summarize`` is)."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--summarize", nargs="+", metavar="JSONL",
                        help="summarize episodes saved from earlier calls (their output) instead of running any")
    parser.add_argument("--sim", choices=["ours", "reference"])
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="faithful", help="ours only")
    parser.add_argument("--seeds", type=int, default=seeds)
    parser.add_argument("--first-seed", type=int, default=0)
    return parser


def parse(parser: argparse.ArgumentParser) -> argparse.Namespace:
    args = parser.parse_args()
    if args.sim is None and not args.summarize:
        parser.error("--sim is required (ours or reference) unless --summarize is given")
    return args


def main() -> None:
    parser = side_by_side_parser(__doc__, seeds=6)
    parser.add_argument("--robot", default="sawyer")
    parser.add_argument("--policy", choices=["lip", "random"], default="lip",
                        help="ours only: the lip pour, or random arm actions (seeded by the episode's seed)")
    parser.add_argument("--reference-person", choices=["static", "controllable"], default="static",
                        help="reference only: AG's robot-only env (its person rigid) or its co-optimisation env "
                             "(the head driven, as in ours)")
    parser.add_argument("--without-person-contact", action="store_true",
                        help="the cup and the water pass through the person (which part of a result is the face's)")
    args = parse(parser)
    if args.summarize:
        return summarize(args.summarize)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    contact = not args.without_person_contact
    if args.sim == "ours":
        env = VARIANTS[args.variant](robot=args.robot, impairment="none", terminate_on_success=False)
        run: Callable[[int], dict[str, Any]] = lambda seed: ours_episode(env, seed, args.policy, contact)  # noqa: E731
    else:
        run = lambda seed: reference_episode(args.robot, seed, contact, args.reference_person)  # noqa: E731
    reference = "AG 1.0" + (", person controllable" if args.reference_person == "controllable" else "")
    variant = (args.variant if args.sim == "ours" else reference) + ("" if contact else " without person contact")
    rows = []
    for seed in seeds:
        rows.append(run(seed))
        print(json.dumps({"sim": args.sim, "variant": variant, **rows[-1]}), flush=True)
    print(json.dumps(summary(rows)), flush=True)


if __name__ == "__main__":
    main()
