"""The reward audit: every reward term, success rule and preference feature of ours against the reference.

``REFERENCE`` holds the numbers Assistive Gym 1.0 computes at the configurations of ``reference_cases.py``
(its own ``step`` and ``human_preferences``, printed by ``benchmarks/reference_rewards.py`` on stock
PyBullet 3.2.7 through ``../shared/reference-sim``). Each test puts ours in the same configuration and
compares. The reference's numbers are constants here, so a change to our formulas fails these tests.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
import reference_cases as cases
from humanaware_envs.bodies.human import arm_surface_targets
from humanaware_envs.preferences import PREFERENCE_SETTINGS, preference_features
from humanaware_envs.tasks.bed_bathing import SUCCESS_FRACTION
from humanaware_envs.tasks.delivery import DrinkingEnv, FeedingEnv, cup_tilt_term

REFERENCE = {
    # drinking.py: reward_tilt = -|roll of its cup frame - π/2| (weight cup_tilt_weight 0.1)
    "tilt": {"upright": -1.5707963267948966, "towards 1": -1.5533430213216266, "towards 45": -0.7853980981635735,
             "towards 90": -0.0, "away 1": -4.694935615309044, "away 45": -3.9269906416183464,
             "away 90": -3.141592653589793},
    "drinking pose": {"reward_distance_mouth_target": -0.05444775181156377, "reward_tilt": -1.0471974894321918},
    "drinking particles": {"reward_water": 9.0, "reward_distance_mouth_target": -0.11056671205890871,
                           "reward_tilt": -1.5707963267948966},
    "feeding particles": {"reward_food": 15.0, "reward_distance_mouth_target": -0.09643650760992946},
    "success from": {"feeding": 6, "drinking": 48, "bed_bathing male": 39, "bed_bathing female": 28},
    # bed_bathing.py generate_targets: (count, mean, first, last) per arm part, link frames
    "targets": {
        "male": [(81, (-1e-05, 2.7e-05, -0.1395), (0.0, -0.043, -0.0279), (0.02776, -0.032839, -0.2511)),
                 (48, (-0.003851, 0.003256, -0.1285), (0.0, -0.033, -0.028556), (0.032541, 0.005483, -0.228444))],
        "female": [(56, (-0.001288, 0.001858, -0.132), (0.0, -0.0355, -0.029333), (0.033249, -0.01244, -0.234667)),
                   (35, (-0.002897, 0.002209, -0.117), (0.0, -0.027, -0.02925), (0.026037, 0.007148, -0.20475))],
    },
    # env.py human_preferences: config.ini weights and the raw terms (velocity, force_nontarget,
    # high_target_forces, food_hit_human, food_velocities) with the score
    "preference weights": (0.25, 0.01, 0.05, 1.0, 1.0),
    "preferences": {
        "mouth": {  # Feeding and Drinking (identical in the reference)
            "still": ((-0.0, -0.0, 0.0, 0.0, 0.0), 0.0),
            "tool below 10 N": ((-0.3, -12.0, 0.0, 0.0, 0.0), -0.195),
            "tool at 10 N, hits, fast water": ((-0.3, -12.0, -10.0, -2.0, -0.75), -3.4450000000000003),
            "robot body only": ((-0.05, -4.0, 0.0, -1.0, -1.0), -2.0525),
        },
        "bed_bathing": {
            "still": ((-0.0, -0.0, 0.0, 0.0, 0.0), 0.0),
            "tool below 10 N": ((-0.3, -2.01, 0.0, 0.0, 0.0), -0.09509999999999999),
            "tool at 10 N, hits, fast water": ((-0.3, -2.0, -10.0, 0.0, 0.0), -0.595),
            "robot body only": ((-0.05, -4.0, 0.0, 0.0, 0.0), -0.052500000000000005),
        },
    },
}


def _tilted(degrees: float) -> tuple[float, float, float, float]:
    return p.getQuaternionFromEuler((math.radians(degrees), 0.0, 0.0))


@pytest.mark.parametrize("name", list(cases.CUP_TILTS))
def test_cup_tilt_term_is_the_references(name):
    """Upright costs 0.157 per step, 90° towards the person 0; just past upright away it jumps to 0.47."""
    ours = cup_tilt_term(_tilted(cases.CUP_TILTS[name]))
    assert ours == pytest.approx(REFERENCE["tilt"][name], abs=1e-6)
    assert DrinkingEnv.tilt_weight * ours == pytest.approx(0.1 * REFERENCE["tilt"][name], abs=1e-7)


def _matched(env_class):
    """A task as the reference probe starts it: no impairment, male, seed 0, every episode 200 steps."""
    env = env_class(impairment="none", gender="male", terminate_on_success=False)
    env.reset(seed=0)
    return env


@pytest.fixture(scope="module")
def drinking():
    env = _matched(DrinkingEnv)
    yield env
    env.close()


def test_the_cup_is_held_as_the_reference_holds_it(drinking):
    """At reset the reference's cup is upright with its axes along the world's, tilt term -1.555 (seed 0,
    Sawyer). The term is not symmetric in the cup's spin (a cup spun 1 rad reads -3π/2), so the grip matters."""
    assert cup_tilt_term(drinking.tool_orientation) == pytest.approx(-math.pi / 2, abs=0.05)
    rotation = np.asarray(p.getMatrixFromQuaternion(drinking.tool_orientation)).reshape(3, 3)
    np.testing.assert_allclose(rotation, np.eye(3), atol=0.03)
    assert cup_tilt_term(p.getQuaternionFromEuler((0.0, 0.0, 1.0))) == pytest.approx(-1.5 * math.pi, abs=1e-6)


@pytest.fixture(scope="module")
def feeding():
    env = _matched(FeedingEnv)
    yield env
    env.close()


def _configure(env, tool_position, tool_orientation, particle_positions) -> None:
    """Teleport the tool and the particles, as the reference probe does, and read the state."""
    c = env.client
    p.resetBasePositionAndOrientation(env.tool, list(tool_position), list(tool_orientation), physicsClientId=c)
    env.particles.live[:] = True
    env.particles.active[:] = True
    for body, pos in zip(env.particles.ids, particle_positions):
        p.resetBasePositionAndOrientation(int(body), list(pos), (0, 0, 0, 1), physicsClientId=c)
    p.performCollisionDetection(physicsClientId=c)
    env._read_state()
    env._mouth = np.asarray(cases.MOUTH)


def _terms(env) -> dict[str, float]:
    """Our step's reward split into the reference's terms (distance, tilt, particles)."""
    distance = -float(np.linalg.norm(env._mouth - env.delivery_point()))
    extra = env._extra_reward()
    total = env._task_step().task_reward
    return {"distance": distance, "extra": extra, "particles": total - distance - extra}


def test_drinking_distance_and_tilt_at_a_pose(drinking):
    position = np.asarray(cases.CUP_POSE["position"])
    _configure(drinking, position, _tilted(cases.CUP_POSE["tilt"]),
               [position + cases.CUP_PARTICLE_OFFSET] * drinking.particles.count)
    ref = REFERENCE["drinking pose"]
    terms = _terms(drinking)
    assert terms["distance"] == pytest.approx(ref["reward_distance_mouth_target"], abs=1e-6)
    assert terms["extra"] == pytest.approx(0.1 * ref["reward_tilt"], abs=1e-7)
    assert terms["particles"] == pytest.approx(0.0, abs=1e-9)


def test_drinking_water_rewards(drinking):
    """+10 for the particle at the mouth, -1 for the one far from the cup, 0 for the water in the cup."""
    position = np.asarray(cases.CUP_POSE["position"])
    positions = [np.add(cases.MOUTH, cases.MOUTH_PARTICLE_OFFSET), position + cases.SPILL_PARTICLE_OFFSET]
    positions += [position + cases.CUP_PARTICLE_OFFSET] * (drinking.particles.count - 2)
    _configure(drinking, position, _tilted(0.0), positions)
    ref = REFERENCE["drinking particles"]
    terms = _terms(drinking)
    assert terms["distance"] == pytest.approx(ref["reward_distance_mouth_target"], abs=1e-6)
    assert terms["extra"] == pytest.approx(0.1 * ref["reward_tilt"], abs=1e-7)
    assert terms["particles"] == pytest.approx(ref["reward_water"], abs=1e-6)


def test_feeding_distance_and_food_rewards(feeding):
    spoon = np.asarray(cases.SPOON_POSITION)
    positions = [np.add(cases.MOUTH, cases.MOUTH_PARTICLE_OFFSET), spoon + cases.SPILL_PARTICLE_OFFSET]
    positions += [spoon + cases.SPOON_PARTICLE_OFFSET] * (feeding.particles.count - 2)
    _configure(feeding, spoon, (0.0, 0.0, 0.0, 1.0), positions)
    ref = REFERENCE["feeding particles"]
    terms = _terms(feeding)
    assert terms["distance"] == pytest.approx(ref["reward_distance_mouth_target"], abs=1e-6)
    assert terms["extra"] == 0.0
    assert terms["particles"] == pytest.approx(ref["reward_food"], abs=1e-6)


def _smallest_success(total: int, fraction: float) -> int:
    return next(n for n in range(total + 1) if n >= fraction * total)


def test_success_rules():
    ref = REFERENCE["success from"]
    assert FeedingEnv.success_count == ref["feeding"]
    assert DrinkingEnv.success_count == ref["drinking"]
    for gender in ("male", "female"):
        total = sum(len(part) for part in arm_surface_targets(gender))
        assert _smallest_success(total, SUCCESS_FRACTION) == ref[f"bed_bathing {gender}"]


@pytest.mark.parametrize("gender", ["male", "female"])
def test_wiping_targets_are_the_references(gender):
    for ours, (count, mean, first, last) in zip(arm_surface_targets(gender), REFERENCE["targets"][gender]):
        assert len(ours) == count
        np.testing.assert_allclose(ours.mean(0), mean, atol=2e-6)
        np.testing.assert_allclose(ours[0], first, atol=2e-6)
        np.testing.assert_allclose(ours[-1], last, atol=2e-6)


@pytest.mark.parametrize("task", ["mouth", "bed_bathing"])
@pytest.mark.parametrize("case", list(cases.PREFERENCE_INPUTS))
def test_preference_features_and_score(task, case):
    speed, total, tool, hits, speeds = cases.PREFERENCE_INPUTS[case]
    particles = {"hits": hits, "mouth_speed": float(sum(speeds))} if task == "mouth" else {}
    ours = preference_features(speed, total, tool, tool_is_nontarget=task == "mouth", **particles)
    terms, score = REFERENCE["preferences"][task][case]
    np.testing.assert_allclose(ours, terms, atol=1e-12)
    weights = np.asarray(PREFERENCE_SETTINGS["setting0"])
    np.testing.assert_allclose(weights, REFERENCE["preference weights"])
    assert float(weights @ ours) == pytest.approx(score, abs=1e-12)
