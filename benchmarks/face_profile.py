"""The face in front of Drinking's mouth target, in each simulator: where a cup pressed on it meets it.

    PYTHONPATH=. python benchmarks/face_profile.py --sim ours > ours.jsonl
    PYTHONPATH=. python benchmarks/face_profile.py --sim ours --variant no_nose > ours_no_nose.jsonl
    AG_SRC=/path/to/assistive-gym ../agvenv/bin/python benchmarks/face_profile.py --sim reference > reference.jsonl

(the reference's Python: ``benchmarks/reference_sim.py``). For each gender: the Drinking env's reset (Sawyer), the
head's three joints set to 0 (the reset draws them at random), the mouth target computed for that pose (ours:
``mouth_position``; the reference: its ``generate_target`` offset on the head link), then, on a grid of heights
(``DZ``, metres from the mouth target's) in three vertical planes (``DX`` to either side of it), the face's surface
found by bisection along the person's facing axis (y; the person faces -y): the y at which a 0.5 mm probe sphere
starts to touch the person. Printed: one JSON line per gender with, per plane, the surface's y minus the mouth
target's, in cm (negative: the face stands in front of the mouth there).
"""
from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import pybullet as p

HEAD_JOINTS = (21, 22, 23)  # head x, y, z in both people
DZ = tuple(round(0.01 * k, 2) for k in range(-6, 7))
DX = (-0.03, 0.0, 0.03)
SEEDS = {"male": 2, "female": 0}  # starts of that gender in ours (the reference takes the gender as given)
REFERENCE_MOUTH = {"male": (0.0, -0.11, 0.03), "female": (0.0, -0.1, 0.03)}  # drinking.py's generate_target


def ours_face(gender: str, variant: str = "faithful") -> tuple[Any, int, int, np.ndarray]:
    from drinking_fidelity import VARIANTS  # benchmarks/ is on the path

    env = VARIANTS[variant](robot="sawyer", impairment="none", terminate_on_success=False)
    env.reset(seed=SEEDS[gender])
    if env.human.gender != gender:
        raise SystemExit(f"seed {SEEDS[gender]} draws a {env.human.gender} person, not {gender}")
    _neutral_head(env.client, env.human.body)
    return env, env.client, env.human.body, np.asarray(env.human.mouth_position())


def reference_face(gender: str) -> tuple[Any, int, int, np.ndarray]:
    import reference_sim  # benchmarks/ is on the path when run as a script

    env = reference_sim.make_env("drinking", "sawyer", gender=gender, seed=SEEDS[gender])
    _neutral_head(env.id, env.human.body)
    head_pos, head_orn = env.human.get_pos_orient(env.human.head)
    mouth = p.multiplyTransforms(head_pos, head_orn, REFERENCE_MOUTH[gender], (0, 0, 0, 1), physicsClientId=env.id)[0]
    return env, env.id, env.human.body, np.asarray(mouth)


def _neutral_head(client: int, body: int) -> None:
    for joint in HEAD_JOINTS:
        p.resetJointState(body, joint, 0.0, physicsClientId=client)


def surface_y(client: int, body: int, probe: int, x: float, z: float, y_front: float, y_back: float) -> float:
    """The y (between ``y_front`` and ``y_back``) at which the probe at (x, ·, z) first touches ``body``."""
    front, back = y_front, y_back
    for _ in range(25):  # 0.25 m / 2**25: well under a micrometre
        middle = (front + back) / 2
        p.resetBasePositionAndOrientation(probe, (x, middle, z), (0, 0, 0, 1), physicsClientId=client)
        if p.getClosestPoints(probe, body, 0.0, physicsClientId=client):
            back = middle
        else:
            front = middle
    return front


def profile(client: int, body: int, mouth: np.ndarray) -> dict[str, list[float]]:
    """Per plane ``DX``: the face's y minus the mouth's (cm) at the heights ``DZ``."""
    shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.0005, physicsClientId=client)
    probe = p.createMultiBody(0, shape, -1, (0.0, 0.0, 5.0), physicsClientId=client)
    return {f"{dx:+.2f}": [round(100 * (surface_y(client, body, probe, mouth[0] + dx, mouth[2] + dz, mouth[1] - 0.15,
                                                  mouth[1] + 0.1) - mouth[1]), 2) for dz in DZ] for dx in DX}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sim", choices=["ours", "reference"], required=True)
    parser.add_argument("--variant", default="faithful", help="ours only: a variant of drinking_fidelity.py")
    args = parser.parse_args()
    for gender in SEEDS:
        env, client, body, mouth = ours_face(gender, args.variant) if args.sim == "ours" else reference_face(gender)
        variant = {"variant": args.variant} if args.sim == "ours" else {}
        print(json.dumps({"sim": args.sim, **variant, "gender": gender, "dz_m": DZ,
                          "mouth": np.round(mouth, 4).tolist(), "face_y_minus_mouth_cm": profile(client, body, mouth)}),
              flush=True)
        env.close()


if __name__ == "__main__":
    main()
