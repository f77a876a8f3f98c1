"""The rig as 3-D parts at an angle (ROS-free).

What the ``viz`` node publishes as markers and ``aeropend animate`` draws.

Frame (``world``): x to the right, z up, the pivot at the origin and its axis along +y.
The angle θ of eq. 2.1 (Breganon 2021; eq. 1 of Yamanaka 2024) is 0 with the rod hanging
down and grows as a rotation about +y, so the rod points along

    d(θ) = R_y(θ) (0, 0, −1) = (−sin θ, 0, −cos θ)

and a positive torque pushes it along dd/dθ = R_y(θ) (−1, 0, 0). Every part fixed to the
rod has the orientation quaternion of R_y(θ), (0, sin θ/2, 0, cos θ/2): the angle is read
back from a rod marker as ``2 atan2(q.y, q.w)`` (:func:`angle_of`).

Parts are sized from the rig file where it says (rod and arm lengths, the counterweight's
mass); neither paper gives a propeller's diameter, so it is drawn at 5 in (0.127 m), and
the counterweight as a steel sphere of the rig's ``m2``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from .rig import Rig

PROPELLER_DIAMETER = 0.127  # 5 in: not in either paper
ROD_DIAMETER = 0.012
STEEL_DENSITY = 7850.0  # kg/m^3: the counterweight's size from its mass
GHOST_ALPHA = 0.3
#: thrust arrow lengths: per motor volt (16 V, the pi step's peak, is 0.32 m, about the rod),
#: and per N m of applied torque on a rig without a voltage model (0.3 N m is 0.3 m)
ARROW_PER_VOLT = 0.02
ARROW_PER_NEWTON_METRE = 1.0

CYLINDER, SPHERE, BOX, ARROW, TEXT = 'cylinder', 'sphere', 'box', 'arrow', 'text'

Vector = tuple[float, float, float]
Quaternion = tuple[float, float, float, float]  # x, y, z, w
Color = tuple[float, float, float, float]  # r, g, b, a

GREY: Color = (0.6, 0.6, 0.62, 1.0)
DARK: Color = (0.25, 0.25, 0.28, 1.0)
BLUE: Color = (0.2, 0.45, 0.85, 0.9)
ORANGE: Color = (0.95, 0.55, 0.1, 0.9)
RED: Color = (0.9, 0.15, 0.15, 1.0)
GREEN: Color = (0.2, 0.8, 0.3, GHOST_ALPHA)
WHITE: Color = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Part:
    """One shape, as a ``visualization_msgs/Marker`` holds it.

    A pose (the shape's centre; a cylinder's axis is its local z), a size (``scale``:
    diameters and length; a text's height in z), a colour, an arrow's two ``points``
    (world, with the identity pose), a text's ``text``.
    """

    name: str
    shape: str
    position: Vector = (0.0, 0.0, 0.0)
    orientation: Quaternion = (0.0, 0.0, 0.0, 1.0)
    scale: Vector = (1.0, 1.0, 1.0)
    color: Color = WHITE
    points: tuple[Vector, ...] = ()
    text: str = ''


def rotation_y(angle: float) -> Quaternion:
    """Return the quaternion of a rotation by ``angle`` about +y."""
    return (0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle))


def angle_of(q: Quaternion) -> float:
    """Return the angle of a rotation about +y (the inverse of :func:`rotation_y`, mod 2π)."""
    return 2.0 * math.atan2(q[1], q[3])


def rotate(q: Quaternion, v: Vector) -> Vector:
    """``v`` rotated by the unit quaternion ``q``."""
    x, y, z, w = q
    # v + 2 w (u × v) + 2 u × (u × v), u = (x, y, z)
    cx, cy, cz = y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]
    return (
        v[0] + 2.0 * (w * cx + y * cz - z * cy),
        v[1] + 2.0 * (w * cy + z * cx - x * cz),
        v[2] + 2.0 * (w * cz + x * cy - y * cx),
    )


def axis_endpoints(part: Part) -> tuple[Vector, Vector]:
    """Return the two ends of a cylinder's (or box's) local z axis, in the world."""
    half = rotate(part.orientation, (0.0, 0.0, 0.5 * part.scale[2]))
    p = part.position
    return (
        (p[0] - half[0], p[1] - half[1], p[2] - half[2]),
        (p[0] + half[0], p[1] + half[1], p[2] + half[2]),
    )


def _along(theta: float, r: float, offset: float = 0.0) -> Vector:
    """Return the point ``r`` along the rod from the pivot, ``offset`` across it.

    ``offset`` is along the direction a positive torque pushes the rod.
    """
    s, c = math.sin(theta), math.cos(theta)
    return (-r * s - offset * c, 0.0, -r * c + offset * s)


@dataclass(frozen=True)
class _Propeller:
    name: str
    r: float  # along the rod [m]
    side: float  # +1: its thrust gives a positive torque; -1: a negative one
    color: Color


class RigDrawing:
    """The parts of one rig at an angle.

    Parameters
    ----------
    rig : Rig
        ``two_propeller`` (Breganon 2021): a rod of length 2 l1 from the pivot and two
        propellers back to back at l2, the left one pushing towards positive θ (each
        drawn on the side it pushes towards, its arrow starting at its disc).
        ``counterweight`` (Yamanaka 2024): one propeller at L1 and a counterweight of
        mass m2 at L2 on the other side of the pivot.
    """

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        p = rig.params
        if rig.model == 'two_propeller':
            self.rod = (0.0, max(2.0 * p['l1'], p['l2']))
            self.propellers: tuple[_Propeller, ...] = (
                _Propeller('left_propeller', p['l2'], 1.0, BLUE),
                _Propeller('right_propeller', p['l2'], -1.0, ORANGE),
            )
            self.counterweight: tuple[float, float] | None = None
        else:
            radius = (3.0 * p['m2'] / (4.0 * math.pi * STEEL_DENSITY)) ** (1.0 / 3.0)
            self.rod = (-p['L2'], p['L1'])
            self.propellers = (_Propeller('propeller', p['L1'], 1.0, BLUE),)
            self.counterweight = (p['L2'], radius)
        self.reach = max(abs(r) for r in self.rod) + 0.5 * PROPELLER_DIAMETER

    def _rod(self, name: str, theta: float, color: Color) -> Part:
        start, end = self.rod
        return Part(
            name,
            CYLINDER,
            _along(theta, 0.5 * (start + end)),
            rotation_y(theta),
            (ROD_DIAMETER, ROD_DIAMETER, end - start),
            color,
        )

    def parts(
        self,
        theta: float,
        reference: float | None = None,
        thrusts: Sequence[float] = (),
        label: str = '',
    ) -> list[Part]:
        """Return every part at angle ``theta`` [rad].

        Stand, pivot, rod, propellers, counterweight, one thrust arrow per propeller
        (``thrusts[i]``: its length [m]; a propeller's thrust never pulls, so a negative one
        draws nothing), the ghost rod at ``reference`` (if given), and ``label`` above the
        pivot (if given). The list is the same length and order for every angle, so part
        ``i`` is always the same thing.
        """
        q = rotation_y(theta)
        disc = rotation_y(theta + 0.5 * math.pi)  # a disc's axis along the thrust
        parts = [
            Part(
                'stand',
                BOX,
                (0.0, -0.05, -0.5 * self.reach),
                (0.0, 0.0, 0.0, 1.0),
                (0.03, 0.02, self.reach),
                DARK,
            ),
            Part(
                'pivot',
                CYLINDER,
                (0.0, 0.0, 0.0),
                (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)),
                (0.025, 0.025, 0.1),
                DARK,
            ),
            self._rod('rod', theta, GREY),
        ]
        # back to back on a two-propeller rig, each on the side it pushes towards
        offset = 0.03 if len(self.propellers) > 1 else 0.0
        for i, prop in enumerate(self.propellers):
            centre = _along(theta, prop.r, prop.side * offset)
            parts.append(
                Part(
                    prop.name,
                    CYLINDER,
                    centre,
                    disc,
                    (PROPELLER_DIAMETER, PROPELLER_DIAMETER, 0.008),
                    prop.color,
                )
            )
            length = max(thrusts[i], 0.0) if i < len(thrusts) else 0.0
            tip = _along(theta, prop.r, prop.side * (offset + length))
            parts.append(
                Part(
                    f'{prop.name}_thrust',
                    ARROW,
                    scale=(0.012, 0.025, 0.03),
                    color=RED if length > 0.0 else (0.9, 0.15, 0.15, 0.0),
                    points=(centre, tip),
                )
            )
        if self.counterweight is not None:
            r, radius = self.counterweight
            parts.append(
                Part('counterweight', SPHERE, _along(theta, -r), q, (2.0 * radius,) * 3, DARK)
            )
        ghost = self._rod('reference', theta if reference is None else reference, GREEN)
        if reference is None:
            ghost = Part(
                ghost.name,
                ghost.shape,
                ghost.position,
                ghost.orientation,
                ghost.scale,
                (0.0, 0.0, 0.0, 0.0),
            )
        parts.append(ghost)
        parts.append(
            Part(
                'label',
                TEXT,
                (0.0, 0.0, self.reach + 0.05),
                scale=(0.0, 0.0, 0.04),
                color=WHITE,
                text=label,
            )
        )
        return parts
