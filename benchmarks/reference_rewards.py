"""The reference's reward terms at the audit's configurations (``tests/reference_cases.py``), as JSON.

    AG_SRC=/path/to/assistive-gym PYTHONPATH=. ../agvenv/bin/python benchmarks/reference_rewards.py

(``benchmarks/reference_sim.py`` says which Python.) For each case the reference env (Sawyer, male,
no impairment, seed 0, reset) is put in the configuration (tool pose, mouth target, particle positions)
and Assistive Gym's own ``step`` runs without its physics (``take_step`` is skipped); the printed terms
are its local variables at return. Preference terms come from its ``human_preferences`` called with the
case's inputs; success thresholds from its success expression at every count. Paste the output into
``tests/test_reference_rewards.py`` (``REFERENCE``).
"""
from __future__ import annotations

import json
import sys
from typing import Any

import numpy as np
import reference_sim  # benchmarks/ is on the path when run as a script

sys.path.insert(0, str(reference_sim.REPO / "tests"))
import reference_cases as cases  # noqa: E402

ZERO_ACTION = np.zeros(7, dtype=np.float32)


def _quat_x(degrees: float) -> tuple:
    import pybullet as p
    return p.getQuaternionFromEuler((np.deg2rad(degrees), 0.0, 0.0))


def _mesh_orientation(body_orientation) -> tuple:
    """The reference mesh's orientation for one of our cup or spoon orientations: ours ∘ Rx(π/2)
    (the inverse of ``tools.UPSTREAM_TO_BODY``, Rx(-π/2))."""
    import pybullet as p
    return p.multiplyTransforms((0, 0, 0), body_orientation, (0, 0, 0), _quat_x(90.0))[1]


def _place(env: Any, tool_position, tool_orientation, particles: list, particle_positions: list) -> None:
    import pybullet as p
    p.resetBasePositionAndOrientation(env.tool.body, tool_position, _mesh_orientation(tool_orientation),
                                      physicsClientId=env.id)
    for particle, pos in zip(particles, particle_positions):
        particle.set_base_pos_orient(pos, [0, 0, 0, 1])
    p.performCollisionDetection(physicsClientId=env.id)
    env.target_pos = np.array(cases.MOUTH)


def _step_terms(env: Any) -> dict[str, Any]:
    """AG's step() locals (physics skipped) and its human_preferences() locals."""
    env.take_step = lambda action: None
    _, seen = reference_sim.locals_at_return([type(env).step, type(env).human_preferences],
                                             lambda: env.step(ZERO_ACTION.copy()))
    keep = lambda d: {k: float(v) for k, v in d.items() if k.startswith("reward") and np.isscalar(v)}  # noqa: E731
    return {**keep(seen["step"]), **{f"pref/{k}": v for k, v in keep(seen["human_preferences"]).items()}}


def drinking() -> dict[str, Any]:
    out: dict[str, Any] = {"tilt": {}}
    position = np.array(cases.CUP_POSE["position"])
    for name, degrees in cases.CUP_TILTS.items():
        env = reference_sim.make_env("drinking")
        inside = [position + cases.CUP_PARTICLE_OFFSET] * len(env.waters)  # every particle in the cup
        _place(env, position, _quat_x(degrees), env.waters, inside)
        out["tilt"][name] = _step_terms(env)["reward_tilt"]
        env.close()
    env = reference_sim.make_env("drinking")
    orientation = _quat_x(cases.CUP_POSE["tilt"])
    _place(env, position, orientation, env.waters, [position + cases.CUP_PARTICLE_OFFSET] * len(env.waters))
    out["pose"] = _step_terms(env)
    env.close()
    env = reference_sim.make_env("drinking")
    positions = [np.add(cases.MOUTH, cases.MOUTH_PARTICLE_OFFSET), position + cases.SPILL_PARTICLE_OFFSET]
    positions += [position + cases.CUP_PARTICLE_OFFSET] * (len(env.waters) - 2)
    _place(env, position, _quat_x(0.0), env.waters, positions)
    out["particles"] = _step_terms(env)
    out["success_from"] = _success_from(env, len(positions))
    env.close()
    return out


def feeding() -> dict[str, Any]:
    env = reference_sim.make_env("feeding")
    spoon = np.array(cases.SPOON_POSITION)
    positions = [np.add(cases.MOUTH, cases.MOUTH_PARTICLE_OFFSET), spoon + cases.SPILL_PARTICLE_OFFSET]
    positions += [spoon + cases.SPOON_PARTICLE_OFFSET] * (len(env.foods) - 2)
    _place(env, spoon, _quat_x(0.0), env.foods, positions)
    out = {"particles": _step_terms(env), "success_from": _success_from(env, len(positions))}
    env.close()
    return out


def _success_from(env: Any, total: int) -> int:
    """The smallest count the reference's success rule accepts (its own expression and config)."""
    return next(n for n in range(total + 1) if n >= total * env.config("task_success_threshold"))


def bed_bathing() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for gender in ("male", "female"):
        env = reference_sim.make_env("bed_bathing", gender=gender)
        upper, fore = np.array(env.targets_pos_on_upperarm), np.array(env.targets_pos_on_forearm)
        out[gender] = {"targets": [_summary(upper), _summary(fore)],
                       "success_from": _success_from(env, env.total_target_count)}
        env.close()
    return out


def _summary(points: np.ndarray) -> dict[str, Any]:
    return {"count": len(points), "mean": points.mean(0).round(6).tolist(), "first": points[0].round(6).tolist(),
            "last": points[-1].round(6).tolist()}


def preferences() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for task in ("feeding", "drinking", "bed_bathing"):
        env = reference_sim.make_env(task)
        rows = {}
        for name, (speed, total, tool, hits, speeds) in cases.PREFERENCE_INPUTS.items():
            kwargs = dict(end_effector_velocity=speed, total_force_on_human=total, tool_force_at_target=tool)
            if task != "bed_bathing":  # AG's Bed Bathing passes no particle terms
                kwargs.update(food_hit_human_reward=-hits, food_mouth_velocities=list(speeds))
            score, seen = reference_sim.locals_at_return(
                [type(env).human_preferences], lambda: env.human_preferences(**kwargs))
            local = seen["human_preferences"]
            rows[name] = {"score": float(score), **{k: float(local[k]) for k in (
                "reward_velocity", "reward_force_nontarget", "reward_high_target_forces",
                "reward_food_hit_human", "reward_food_velocities")}}
        out[task] = {"weights": [float(env.C_v), float(env.C_f), float(env.C_hf), float(env.C_fd), float(env.C_fdv)],
                     "inputs": rows}
        env.close()
    return out


def main() -> None:
    print(json.dumps({"drinking": drinking(), "feeding": feeding(), "bed_bathing": bed_bathing(),
                      "preferences": preferences()}, indent=1))


if __name__ == "__main__":
    main()
