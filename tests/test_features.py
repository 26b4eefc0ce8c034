"""Preference features from placed bodies: hits, mouth entries, high forces."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest

from humanaware_envs import PREFERENCE_FEATURES
from humanaware_envs.bodies import human as human_body, tools
from humanaware_envs.particles import PARTICLE_RADIUS

HIT = PREFERENCE_FEATURES.index("particle_hit")
HIGH = PREFERENCE_FEATURES.index("high_forces")
WIPER_CLOTH_HALF_THICKNESS = 0.0025
MOUTH_SPEED = PREFERENCE_FEATURES.index("particle_velocity")


def _zero(env):
    return {k: np.zeros(s.shape, np.float32) for k, s in env.action_space.items()}


@pytest.fixture
def feeding():
    env = gym.make("humanaware/FeedingSawyer-v0", impairment="none", gender="male")
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


def _hold_particle(env, index: int, position) -> int:
    """Put one particle at ``position`` at rest and switch particle gravity off."""
    body = int(env.particles.ids[index])
    p.resetBasePositionAndOrientation(body, list(position), (0, 0, 0, 1), physicsClientId=env.client)
    p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0), physicsClientId=env.client)
    env.world.set_gravity("particles", [])
    return body


def test_particle_entering_the_mouth_scores_and_is_not_a_hit(feeding):
    _hold_particle(feeding, 0, feeding.human.mouth_position())
    _, reward, _, _, info = feeding.step(_zero(feeding))
    assert info["task_progress"] == 1
    assert info["preference_features"][HIT] == 0
    assert info["preference_features"][MOUTH_SPEED] <= 0
    assert reward > 10  # +20 for the particle, minus the distance term
    assert not feeding.particles.live[0] and not feeding.particles.active[0]


def test_particle_landing_on_the_cheek_is_a_hit(feeding):
    head = human_body.HEAD
    cheek_side = feeding.human.mouth_position() + np.array([0.07, 0.02, 0.02])
    body = _hold_particle(feeding, 0, cheek_side)
    closest = p.getClosestPoints(body, feeding.human.body, 0.3, linkIndexB=head, physicsClientId=feeding.client)
    point = min(closest, key=lambda pt: pt[8])
    on_skin = np.asarray(point[6]) + np.asarray(point[7]) * (PARTICLE_RADIUS - 5e-4)
    _hold_particle(feeding, 0, on_skin)
    assert np.linalg.norm(on_skin - feeding.human.mouth_position()) > 0.03  # not the mouth
    _, _, _, _, info = feeding.step(_zero(feeding))
    assert info["preference_features"][HIT] == -1
    assert info["task_progress"] == 0
    _, _, _, _, info = feeding.step(_zero(feeding))
    assert info["preference_features"][HIT] == 0  # a particle hits once


def test_push_of_15_newtons_on_the_arm_is_a_high_force():
    env = gym.make("humanaware/BedBathingSawyer-v0", impairment="none", gender="male").unwrapped
    env.reset(seed=0)
    c = env.client
    p.removeConstraint(env._tool_constraint, physicsClientId=c)
    radius, length = human_body.SPECS["male"].forearm
    forearm_pos, forearm_orn = env.human.link_pose(human_body.RIGHT_ELBOW)
    middle = np.asarray(p.multiplyTransforms(forearm_pos, forearm_orn, (0, 0, -length / 2), (0, 0, 0, 1))[0])
    p.resetBasePositionAndOrientation(env.tool, [0, 0, 2], (0, 0, 0, 1), physicsClientId=c)
    cloth_drop = 2 - p.getLinkState(env.tool, tools.WIPER_CLOTH_LINK, physicsClientId=c)[0][2]
    top = middle[2] + radius + WIPER_CLOTH_HALF_THICKNESS
    p.resetBasePositionAndOrientation(env.tool, [middle[0], middle[1], top + cloth_drop - 5e-4], (0, 0, 0, 1),
                                      physicsClientId=c)
    env.world.set_gravity("push", [(env.tool, -1, 15.0 / 9.81)])  # 15 N straight down
    for _ in range(5):
        _, _, _, _, info = env.step(_zero(env))
    high = -info["preference_features"][HIGH]
    assert 10.0 <= high <= 30.0
    env.close()
