"""Preference features from placed bodies: hits, mouth entries, high forces."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from humanaware_envs import PREFERENCE_FEATURES
from humanaware_envs.bodies import human as human_body
from humanaware_envs.bodies import tools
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
    cheek_side = feeding.human.mouth_position() + np.array([0.07, 0.02, 0.02])
    body = _hold_particle(feeding, 0, cheek_side)
    closest = [pt for link in feeding.human.head_links
               for pt in p.getClosestPoints(body, feeding.human.body, 0.3, linkIndexB=link, physicsClientId=feeding.client)]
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
    """The wiper's cloth, laid along the forearm, pressed onto it with 15 N."""
    env = gym.make("humanaware/BedBathingSawyer-v0", impairment="none", gender="male").unwrapped
    env.reset(seed=0)
    c = env.client
    p.removeConstraint(env._tool_constraint, physicsClientId=c)
    radius, length = human_body.SPECS["male"].forearm
    forearm_pos, forearm_orn = env.human.link_pose(human_body.RIGHT_ELBOW)
    rotation = np.asarray(p.getMatrixFromQuaternion(forearm_orn)).reshape(3, 3)
    axis = rotation[:, 2]
    normal = np.array([0.0, 0.0, 1.0]) - axis[2] * axis
    normal /= np.linalg.norm(normal)
    frame = np.column_stack([axis, np.cross(normal, axis), normal])  # wiper x along the arm, z outwards
    orn = _quaternion(frame)
    p.resetBasePositionAndOrientation(env.tool, [0, 0, 2], (0, 0, 0, 1), physicsClientId=c)
    cloth_drop = 2 - p.getLinkState(env.tool, tools.WIPER_CLOTH_LINK, physicsClientId=c)[0][2]
    surface = np.asarray(forearm_pos) - axis * length / 2 + normal * radius
    base = surface + normal * (cloth_drop + WIPER_CLOTH_HALF_THICKNESS - 5e-4)
    p.resetBasePositionAndOrientation(env.tool, base.tolist(), orn, physicsClientId=c)
    for human_link in range(-1, p.getNumJoints(env.human.body, physicsClientId=c)):
        for wiper_link in (-1, 0, tools.WIPER_CLOTH_LINK):  # only the cloth touches, and only the forearm
            if (wiper_link, human_link) != (tools.WIPER_CLOTH_LINK, human_body.RIGHT_ELBOW):
                p.setCollisionFilterPair(env.tool, env.human.body, wiper_link, human_link, 0, physicsClientId=c)
    for link in env.human.controllable:  # a rigid arm: the push must not move it away
        p.changeDynamics(env.human.body, int(link), mass=0, physicsClientId=c)
    env.world.set_gravity("human", [])
    env.world.set_gravity("push", [(env.tool, -1, 15.0 / 9.81)], direction=tuple(normal))
    highs = []
    for _ in range(5):
        _, _, _, _, info = env.step(_zero(env))
        highs.append(-info["preference_features"][HIGH])
    assert 10.0 <= max(highs) <= 30.0, highs
    env.close()


def _quaternion(m: np.ndarray) -> list[float]:
    """(x, y, z, w) of a proper rotation matrix (Shepperd's method)."""
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    return q
