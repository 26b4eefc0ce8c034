"""Food and water particles: lattice spawn, mouth / spill / hit bookkeeping.

Two sets are tracked as in Assistive Gym: *live* particles can still reach the
mouth or spill; *active* particles can still hit the person.  A particle that is
neither is parked far away without gravity, so it costs the solver nothing.

Live particles can also be *frozen* (:meth:`Particles.freeze`): held rigidly in a frame (Drinking's cup) while
parked, so that water resting in a carried cup costs nothing, and put back where the frame has taken them,
with its velocity, when :meth:`Particles.release` is called. Only Drinking's ``water="rigid_when_settled"``
uses it; the default keeps every live particle simulated.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pybullet as p

from humanaware_envs.world import PhysicsWorld

PARTICLE_RADIUS = 0.005
PARTICLE_MASS = 0.001
MOUTH_RADIUS = 0.03  # a live particle this close to the mouth target is eaten / drunk
SPILL_DISTANCE = 0.1  # a live particle with no tool surface this close has spilled
_PARK_ORIGIN = np.array([1000.0, 1000.0, 1000.0])


@dataclass
class ParticleEvents:
    """What the particles did during one env step."""

    entered_mouth: int = 0
    spilled: int = 0
    hit: int = 0
    mouth_speed: float = 0.0  # sum of speeds of the particles that entered the mouth


class Particles:
    """A fixed set of sphere particles created once and re-used every episode.

    :param world: the physics world (particles get gravity through its load).
    :param per_axis: lattice size along x, y, z (8 food = 2x2x2, 64 water = 4x4x4).
    :param lattice_origin: world offset of lattice point (0, 0, 0) from the tool position.
    :param spacing: lattice spacing in metres.
    :param maximal_coordinates: rigid "maximal coordinate" bodies instead of multibodies (faster to
        solve, but not seeded-deterministic with our tools; for benchmarks/drinking_cup.py).
    """

    def __init__(self, world: PhysicsWorld, per_axis: int, lattice_origin: tuple[float, float, float],
                 spacing: float = 0.01, maximal_coordinates: bool = False) -> None:
        self.world = world
        grid = np.stack(np.meshgrid(*[np.arange(per_axis)] * 3, indexing="ij"), -1).reshape(-1, 3)
        self.offsets = grid * spacing + np.asarray(lattice_origin)
        self.count = len(self.offsets)
        c = world.client
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=PARTICLE_RADIUS, physicsClientId=c)
        parked = self._park_positions(np.arange(self.count))
        # (rigid "maximal coordinate" bodies solve faster, but their contacts with the
        # tool depend on earlier episodes, which breaks seeded determinism)
        ids = p.createMultiBody(
            PARTICLE_MASS, shape, -1, basePosition=[0, 0, 0], batchPositions=parked.tolist(),
            useMaximalCoordinates=maximal_coordinates, physicsClientId=c,
        )
        self.ids = np.atleast_1d(np.asarray(ids, dtype=int))
        self.live = np.zeros(self.count, dtype=bool)
        self.active = np.zeros(self.count, dtype=bool)
        self.in_mouth = 0
        self._frozen: np.ndarray | None = None  # (count, 3): frozen particles' positions in the frame, else nan
        self._carrier: tuple[int, float] | None = None  # the body carrying frozen water, and its own mass

    @staticmethod
    def _park_positions(indices: np.ndarray) -> np.ndarray:
        return _PARK_ORIGIN + np.stack([indices * 0.05, np.zeros_like(indices), np.zeros_like(indices)], -1)

    def reset(self, tool_position: np.ndarray) -> None:
        """Put every particle back on the lattice above the tool, at rest."""
        c = self.world.client
        for body, pos in zip(self.ids, self.offsets + tool_position):
            p.resetBasePositionAndOrientation(int(body), pos.tolist(), (0, 0, 0, 1), physicsClientId=c)
            p.resetBaseVelocity(int(body), (0, 0, 0), (0, 0, 0), physicsClientId=c)
        self.live[:] = True
        self.active[:] = True
        self.in_mouth = 0
        self._thaw()
        self._refresh_gravity()

    @property
    def frozen(self) -> np.ndarray:
        """Which particles are frozen (held in a frame, parked meanwhile)."""
        return np.zeros(self.count, dtype=bool) if self._frozen is None else ~np.isnan(self._frozen[:, 0])

    def _refresh_gravity(self) -> None:
        """Gravity for the particles still in play (and not frozen)."""
        in_play = self.ids[(self.live | self.active) & ~self.frozen]
        self.world.set_gravity("particles", [(int(b), -1, PARTICLE_MASS) for b in in_play])

    def freeze(self, carrier: int, frame_position: np.ndarray, frame_orientation: np.ndarray) -> None:
        """Hold the live particles where they are in the frame of ``carrier`` (the cup) and park them until
        :meth:`release`; meanwhile the carrier bears their mass and weight, so that the arm feels the water."""
        c = self.world.client
        indices = np.flatnonzero(self.live)
        inverse = p.invertTransform(frame_position, frame_orientation, physicsClientId=c)
        self._frozen = np.full((self.count, 3), np.nan)
        for i, position in zip(indices, self.positions(indices)):
            self._frozen[i] = p.multiplyTransforms(*inverse, position, (0, 0, 0, 1), physicsClientId=c)[0]
        self._park(indices)
        water = len(indices) * PARTICLE_MASS
        own = p.getDynamicsInfo(carrier, -1, physicsClientId=c)[0]
        self._carrier = (carrier, own)
        p.changeDynamics(carrier, -1, mass=own + water, physicsClientId=c)
        self.world.set_gravity("frozen water", [(carrier, -1, water)])
        self._refresh_gravity()

    def release(self, frame_position: np.ndarray, frame_orientation: np.ndarray, linear_velocity: np.ndarray,
                angular_velocity: np.ndarray) -> None:
        """Put the frozen particles back where the frame now holds them, moving with it (rigid-body velocity)."""
        c = self.world.client
        for i in np.flatnonzero(self.frozen):
            position = np.asarray(p.multiplyTransforms(frame_position, frame_orientation, self._frozen[i],
                                                       (0, 0, 0, 1), physicsClientId=c)[0])
            velocity = linear_velocity + np.cross(angular_velocity, position - frame_position)
            p.resetBasePositionAndOrientation(int(self.ids[i]), position.tolist(), (0, 0, 0, 1), physicsClientId=c)
            p.resetBaseVelocity(int(self.ids[i]), velocity.tolist(), (0, 0, 0), physicsClientId=c)
        self._thaw()
        self._refresh_gravity()

    def _thaw(self) -> None:
        """No frozen water: the carrier gets its own mass back and no longer bears the water's weight."""
        if self._carrier is not None:
            carrier, own = self._carrier
            p.changeDynamics(carrier, -1, mass=own, physicsClientId=self.world.client)
            self.world.set_gravity("frozen water", [])
        self._frozen, self._carrier = None, None

    def velocities(self, indices: np.ndarray) -> np.ndarray:
        c = self.world.client
        return np.array([p.getBaseVelocity(int(self.ids[i]), physicsClientId=c)[0] for i in indices]).reshape(-1, 3)

    def positions(self, indices: np.ndarray) -> np.ndarray:
        c = self.world.client
        return np.array([p.getBasePositionAndOrientation(int(self.ids[i]), physicsClientId=c)[0] for i in indices])

    def update(self, mouth: np.ndarray, tool: int, human: int,
               inside_tool: Callable[[np.ndarray], np.ndarray], tool_core: np.ndarray) -> ParticleEvents:
        """Score this step: mouth entries, spills and hits (Assistive Gym's rules).

        :param inside_tool: predicate on (n, 3) positions; particles inside the tool
            (Drinking's cup) are skipped by the mouth and spill checks.
        :param tool_core: world position of a point inside the tool's solid. A particle whose centre
            is closer to it than ``SPILL_DISTANCE`` has tool surface within that distance, so it has
            not spilled and needs no ``getClosestPoints`` query (the same verdict, cheaper).
        """
        c = self.world.client
        events = ParticleEvents()
        touching = {pt[2] for pt in p.getContactPoints(bodyA=human, physicsClientId=c)}
        hit = self.active & np.isin(self.ids, list(touching))
        events.hit = int(hit.sum())

        live_idx = np.flatnonzero(self.live & ~self.frozen)  # frozen water is in its cup
        eaten = np.zeros(self.count, dtype=bool)
        spilled = np.zeros(self.count, dtype=bool)
        if len(live_idx):
            pos = self.positions(live_idx)
            check = ~inside_tool(pos)
            near_mouth = np.linalg.norm(pos - mouth, axis=1) < MOUTH_RADIUS
            near_tool = np.linalg.norm(pos - tool_core, axis=1) < SPILL_DISTANCE
            for k, i in enumerate(live_idx):
                if not check[k]:
                    continue
                body = int(self.ids[i])
                if near_mouth[k]:
                    eaten[i] = True
                    events.mouth_speed += float(np.linalg.norm(p.getBaseVelocity(body, physicsClientId=c)[0]))
                elif not near_tool[k] and not p.getClosestPoints(body, tool, SPILL_DISTANCE, physicsClientId=c):
                    spilled[i] = True
        events.entered_mouth = int(eaten.sum())
        events.spilled = int(spilled.sum())
        self.in_mouth += events.entered_mouth

        changed = hit.any() or eaten.any() or spilled.any()
        self.active &= ~(hit | eaten)
        self.live &= ~(eaten | spilled)
        if changed:
            self._park(np.flatnonzero(~(self.live | self.active) & (hit | eaten | spilled)))
            self._refresh_gravity()
        return events

    def _park(self, indices: np.ndarray) -> None:
        c = self.world.client
        for i, pos in zip(indices, self._park_positions(indices)):
            p.resetBasePositionAndOrientation(int(self.ids[i]), pos.tolist(), (0, 0, 0, 1), physicsClientId=c)
            p.resetBaseVelocity(int(self.ids[i]), (0, 0, 0), (0, 0, 0), physicsClientId=c)
