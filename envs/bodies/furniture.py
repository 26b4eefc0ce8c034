"""Static scene furniture from primitive boxes and cylinders (no meshes).

Each builder returns a body id; all bodies are static (mass 0). Placement follows
Assistive Gym's furniture (docs/environments.md); sizes are ours, chosen so that the seated or lying
person (``human.py``) fits the furniture the way it fits the reference meshes.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pybullet as p

__all__ = [
    "WHEELCHAIR_POS", "TABLE_POS", "BOWL_POS", "BED_POS", "BED_MATTRESS_TOP", "BED_FRICTION",
    "wheelchair", "table", "bowl", "hospital_bed",
]

WHEELCHAIR_POS = (0.0, 0.0, 0.06)
TABLE_POS = (0.25, -1.0, 0.0)
BOWL_POS = (-0.15, -0.65, 0.75)
BED_POS = (-0.1, 0.0, 0.0)
#: world height of the mattress top with the bed at ``BED_POS`` (reference bed mesh: about 0.76).
#: The person at the bed pose lies 5-6 cm above it and drops onto it while settling (section 2.9).
BED_MATTRESS_TOP = 0.76
BED_FRICTION = 5.0

_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_MAX_PARTS = 16  # PyBullet's compound-shape arrays crash (segfault) beyond 16 children
_ALONG_X = tuple(p.getQuaternionFromEuler((0.0, np.pi / 2, 0.0)))

# A part is (geom, size, position, orientation): size = half extents for boxes, (radius, length)
# for cylinders.
_Part = tuple


def _box(half: Sequence[float], pos: Sequence[float], orn: Sequence[float] = _IDENTITY) -> _Part:
    return (p.GEOM_BOX, tuple(half), tuple(pos), tuple(orn))


def _cylinder(radius: float, length: float, pos: Sequence[float], orn: Sequence[float] = _IDENTITY) -> _Part:
    return (p.GEOM_CYLINDER, (radius, length), tuple(pos), tuple(orn))


def _static_body(client: int, parts: Sequence[_Part], pos: Sequence[float], color: Sequence[float],
                 visual_only: Sequence[_Part] = ()) -> int:
    """One static body whose collision shape is the compound of ``parts``."""
    assert len(parts) + len(visual_only) <= _MAX_PARTS, "too many parts for one PyBullet compound shape"
    def arrays(items: Sequence[_Part]) -> dict:
        return dict(
            shapeTypes=[it[0] for it in items],
            halfExtents=[it[1] if it[0] == p.GEOM_BOX else (0, 0, 0) for it in items],
            radii=[it[1][0] if it[0] == p.GEOM_CYLINDER else 0.0 for it in items],
            lengths=[it[1][1] if it[0] == p.GEOM_CYLINDER else 0.0 for it in items],
        )
    col = p.createCollisionShapeArray(**arrays(parts), collisionFramePositions=[it[2] for it in parts],
                                      collisionFrameOrientations=[it[3] for it in parts], physicsClientId=client)
    shown = list(parts) + list(visual_only)
    vis = p.createVisualShapeArray(**arrays(shown), visualFramePositions=[it[2] for it in shown],
                                   visualFrameOrientations=[it[3] for it in shown],
                                   rgbaColors=[color] * len(shown), physicsClientId=client)
    return p.createMultiBody(0.0, col, vis, pos, _IDENTITY, physicsClientId=client)


def wheelchair(client: int, pos: Sequence[float] = WHEELCHAIR_POS) -> int:
    """Wheelchair facing −y. With the default ``pos`` the seat top is at world z 0.435, where the
    seated person's hips rest (male base (0, 0.03, 0.89), female (0, 0.03, 0.86))."""
    seat_top = 0.375  # local; world 0.435
    parts = [
        _box((0.22, 0.21, 0.03), (0.0, -0.04, seat_top - 0.03)),            # seat
        _box((0.22, 0.02, 0.275), (0.0, 0.19, seat_top + 0.275)),           # backrest, front face y 0.17
        _box((0.09, 0.17, 0.01), (0.0, -0.555, -0.015)),                    # footrest, top at world 0.055
        _box((0.02, 0.02, 0.19), (0.0, -0.27, 0.17)),                       # footrest post
    ]
    for sx in (-1.0, 1.0):
        parts += [
            _box((0.03, 0.225, 0.02), (sx * 0.225, -0.075, 0.55)),          # armrest, top at world 0.63
            _box((0.015, 0.015, 0.095), (sx * 0.225, -0.27, seat_top + 0.08)),  # armrest post
            _cylinder(0.30, 0.04, (sx * 0.30, 0.05, 0.24), _ALONG_X),       # drive wheel
            _cylinder(0.06, 0.03, (sx * 0.20, -0.32, 0.0), _ALONG_X),       # caster
        ]
    return _static_body(client, parts, pos, (0.25, 0.25, 0.3, 1.0))


def table(client: int, pos: Sequence[float] = TABLE_POS) -> int:
    """Feeding table: collision is the top only (1.5 × 1 × 0.05 box centred 0.7 up); legs are visual."""
    legs = [_box((0.04, 0.04, 0.35), (sx * 0.65, sy * 0.4, 0.365)) for sx in (-1, 1) for sy in (-1, 1)]
    return _static_body(client, [_box((0.75, 0.5, 0.025), (0.0, 0.0, 0.7))], pos, (0.9, 0.9, 0.9, 1.0),
                        visual_only=legs)


def bowl(client: int, pos: Sequence[float] = BOWL_POS) -> int:
    """Decorative bowl (static): the origin is 0.025 above its bottom, so at ``BOWL_POS`` it stands
    on the table top (z 0.725). Radius 0.07, wall height 0.045."""
    n = 10
    radius, half_h = 0.07, 0.0225
    side = 2 * (radius + 0.003) * np.tan(np.pi / n)
    parts = [_cylinder(0.06, 0.008, (0.0, 0.0, -0.021))]
    for k in range(n):
        a = 2 * np.pi * k / n
        orn = p.getQuaternionFromEuler((0.0, 0.0, a))
        parts.append(_box((0.003, side / 2, half_h), (np.cos(a) * radius, np.sin(a) * radius, -0.025 + half_h), orn))
    return _static_body(client, parts, pos, (0.95, 0.95, 0.85, 1.0))


def hospital_bed(client: int, pos: Sequence[float] = BED_POS) -> int:
    """Bed along y (head end +y) with a pillow; friction 5 (lateral, spinning, rolling)."""
    top = BED_MATTRESS_TOP - pos[2]
    parts = [
        _box((0.45, 1.05, 0.09), (0.0, -0.02, top - 0.09)),                 # mattress
        _box((0.47, 1.10, 0.10), (0.0, 0.0, top - 0.28)),                   # frame
        _box((0.38, 0.26, 0.04), (-0.02, 0.64, top + 0.04)),                # pillow, head end
        _box((0.50, 0.03, 0.58), (0.0, 1.135, 0.58)),                       # headboard, 1.16 high
        _box((0.50, 0.03, 0.35), (0.0, -1.135, 0.35)),                      # footboard, 0.70 high
    ]
    parts += [_box((0.03, 0.03, (top - 0.38) / 2), (sx * 0.44, sy * 1.05, (top - 0.38) / 2))
              for sx in (-1, 1) for sy in (-1, 1)]                          # legs
    body = _static_body(client, parts, pos, (0.9, 0.9, 0.95, 1.0))
    p.changeDynamics(body, -1, lateralFriction=BED_FRICTION, spinningFriction=BED_FRICTION,
                     rollingFriction=BED_FRICTION, physicsClientId=client)
    return body
