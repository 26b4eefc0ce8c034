"""Configurations at which the reward audit evaluates every reward term, in ours and in the reference.

Plain data, shared by ``tests/test_reference_rewards.py`` (ours) and ``benchmarks/reference_rewards.py``
(Assistive Gym 1.0 through ``../shared/reference-sim``, which prints the reference's numbers that the test
holds as constants). Poses use our conventions: world positions, and tool orientations of our bodies
(``humanaware_envs.bodies.tools``: our cup's body is the reference mesh turned by ``UPSTREAM_TO_BODY``).

The person faces world -y, so a cup in front of the mouth tilts *towards the person* when its top turns
towards +y: a rotation about world x by a negative angle.
"""
from __future__ import annotations

#: cup tilts, degrees about world x (negative: towards the person), our cup body upright at 0
CUP_TILTS: dict[str, float] = {
    "upright": 0.0, "towards 1": -1.0, "towards 45": -45.0, "towards 90": -90.0,
    "away 1": 1.0, "away 45": 45.0, "away 90": 90.0,
}
MOUTH = (0.03, -0.08, 1.17)  # a mouth target position, world
#: Drinking: the cup (body origin) tilted 30° towards the person, below and in front of the mouth
CUP_POSE = {"position": (0.02, -0.19, 1.06), "tilt": -30.0}
#: Feeding: the spoon's body origin (its bowl) in front of the mouth
SPOON_POSITION = (0.01, -0.16, 1.12)
#: particle offsets (world) for one scoring step: one at the mouth, one far from the tool (spilled);
#: the rest of the particles sit inside the tool (the cup's water at its axis; the food on the spoon)
MOUTH_PARTICLE_OFFSET = (0.01, 0.0, 0.005)  # from MOUTH
SPILL_PARTICLE_OFFSET = (0.3, 0.0, 0.0)  # from the tool origin
CUP_PARTICLE_OFFSET = (0.0, 0.0, 0.05)  # from the (upright) cup origin, inside its cylinder
SPOON_PARTICLE_OFFSET = (0.0, 0.0, 0.01)  # from the spoon origin

#: inputs of the preference function: end-effector speed, total force on the person (robot body + whole
#: tool), tool force at the target (the cup or spoon; Bed Bathing: the cloth link), particles that hit the
#: person, speeds of the particles that entered the mouth
PREFERENCE_INPUTS: dict[str, tuple[float, float, float, int, tuple[float, ...]]] = {
    "still": (0.0, 0.0, 0.0, 0, ()),
    "tool below 10 N": (0.3, 12.0, 9.99, 0, ()),
    "tool at 10 N, hits, fast water": (0.3, 12.0, 10.0, 2, (0.5, 0.25)),
    "robot body only": (0.05, 4.0, 0.0, 1, (1.0,)),
}
