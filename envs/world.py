"""The physics world: one PyBullet client per env, stepping, gravity, contacts.

Assistive Gym relies on a custom PyBullet build with *per-body* gravity: the
robot, the tool and the person float (gravity 0) while food and water fall.
Stock PyBullet has only world gravity, so here the world gravity is 0 and every
body that should fall gets ``m * g`` as an external force before each
``stepSimulation`` (forces persist across PyBullet's internal sub-steps and are
cleared after the call).  Bodies that should float need no compensation at all.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

TIME_STEP = 0.02  # seconds per stepSimulation
FRAME_SKIP = 5  # stepSimulation calls per env step
GRAVITY = -9.81


class PhysicsWorld:
    """A PyBullet client with Assistive Gym's engine settings.

    :param gui: open the PyBullet GUI instead of a headless DIRECT client.
    :param solver_substeps: PyBullet ``numSubSteps`` (Drinking uses 4).
    :param solver_iterations: PyBullet ``numSolverIterations`` (default 50).
    """

    def __init__(self, gui: bool = False, solver_substeps: int = 0, solver_iterations: int = 50) -> None:
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to PyBullet (is another GUI client open?)")
        c = self.client
        p.setGravity(0, 0, 0, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        p.setRealTimeSimulation(0, physicsClientId=c)
        p.setPhysicsEngineParameter(
            numSubSteps=solver_substeps, numSolverIterations=solver_iterations,
            deterministicOverlappingPairs=1,  # contact order independent of the broadphase's history
            collisionFilterMode=0,  # a pair collides only if each group is in the other's mask (AND)
            # no warm start from cached contact impulses: contacts that persist across a reset
            # (e.g. the person's arm on its chest) would carry one episode into the next
            warmStartingFactor=0.0,
            physicsClientId=c,
        )
        if gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=c)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        plane_visual = p.createVisualShape(
            p.GEOM_BOX, halfExtents=[5, 5, 0.001], visualFramePosition=[0, 0, -0.001],
            rgbaColor=[0.85, 0.85, 0.85, 1.0], physicsClientId=c,
        )
        self.ground = p.createMultiBody(0, plane, plane_visual, physicsClientId=c)
        self._gravity: dict[str, list[tuple[int, int, tuple[float, float, float]]]] = {}

    def set_ground_friction(self, friction: float) -> None:
        p.changeDynamics(
            self.ground, -1, lateralFriction=friction, spinningFriction=0, rollingFriction=0,
            physicsClientId=self.client,
        )

    def set_gravity(self, group: str, links: list[tuple[int, int, float]], g_z: float = GRAVITY,
                    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> None:
        """Make ``(body, link, mass)`` rows of one named group feel gravity ``g_z`` (along ``direction``).

        Setting a group replaces its previous rows; an empty list removes it.
        """
        self._gravity[group] = [(body, link, tuple(mass * g_z * np.asarray(direction))) for body, link, mass in links]

    def step_once(self) -> None:
        """One ``stepSimulation`` with every gravity group applied at the links' centres of mass."""
        c = self.client
        for rows in self._gravity.values():
            for body, link, force in rows:
                if link < 0:
                    com = p.getBasePositionAndOrientation(body, physicsClientId=c)[0]
                else:
                    com = p.getLinkState(body, link, physicsClientId=c)[0]
                p.applyExternalForce(body, link, force, com, p.WORLD_FRAME, physicsClientId=c)
        p.stepSimulation(physicsClientId=c)

    def normal_force(self, body_a: int, body_b: int) -> float:
        """Sum of contact normal forces between two bodies."""
        points = p.getContactPoints(body_a, body_b, physicsClientId=self.client)
        return float(sum(pt[9] for pt in points))

    def close(self) -> None:
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1


def pose_in_frame(pos, orn, frame_pos, frame_orn, client: int) -> tuple[np.ndarray, np.ndarray]:
    """Express a world pose in another frame (e.g. the robot base or the human chest)."""
    inv_pos, inv_orn = p.invertTransform(frame_pos, frame_orn, physicsClientId=client)
    pos_f, orn_f = p.multiplyTransforms(inv_pos, inv_orn, pos, orn, physicsClientId=client)
    return np.asarray(pos_f), np.asarray(orn_f)
