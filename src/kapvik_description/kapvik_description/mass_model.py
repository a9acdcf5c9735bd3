"""Mass model of the Kapvik arm: each moving link's mass, centre of mass and inertia.

Pure Python (no rclpy), SI units. Built from the RobotDescription only, so the URDF, our
Newton-Euler and Pinocchio all see the same bodies. What a link carries (brief sec. 3):

- its structural tube, if the joint record has one: a thin-walled hollow cylinder along the
  link's x axis from this joint's origin to the next joint's, of length = the next joint's
  MDH `a`, about its centre Ixx = m (R^2 + r^2) / 2 (along the tube) and
  Iyy = Izz = m (R^2 + r^2) / 4 + m l^2 / 12;
- the actuator of the next joint as a point mass at the next joint's frame origin: its
  stator is bolted to the distal end of this link (its rotor inertia is the reflected
  G^2 Jm of the next joint, not part of the link);
- on the last link, the tool (scoop and camera) as a point mass at the tool point, and the
  payload the tool carries (robot.payload, the sample in the scoop) with its centre of mass
  and inertia given in the tool frame (which has the last link frame's axes).

The actuator of the first joint sits on the deck and does not move with the arm, so it
appears in no link.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from kapvik_description.model import Joint, RobotDescription

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LinkInertia:
    """Rigid-body parameters of one link, in its own (MDH) link frame."""

    name: str           # the link name (the joint's child_link)
    mass: float         # kg
    com: FloatArray     # (3,) m, centre of mass in the link frame
    inertia: FloatArray  # (3, 3) kg m^2, inertia tensor about the centre of mass


@dataclass(frozen=True)
class _Body:
    """One mass element: mass, centre of mass, inertia about that centre."""

    mass: float
    com: FloatArray
    inertia: FloatArray


def next_joint_origin(joint: Joint) -> FloatArray:
    """Origin of this joint's frame in its parent's frame: Rx(alpha) (a, 0, d) (report eq. 2)."""
    alpha, a, d = joint.mdh.alpha, joint.mdh.a, joint.mdh.d
    return np.array([a, -math.sin(alpha) * d, math.cos(alpha) * d])


def tube_body(joint: Joint, length: float) -> _Body:
    """The link's tube of the given length along +x from the joint origin."""
    tube = joint.tube
    assert tube is not None
    mass = tube.mass(length)
    radial = tube.outer_radius ** 2 + tube.inner_radius ** 2
    axial_inertia = mass * radial / 2.0
    transverse_inertia = mass * radial / 4.0 + mass * length ** 2 / 12.0
    return _Body(mass=mass, com=np.array([length / 2.0, 0.0, 0.0]),
                 inertia=np.diag([axial_inertia, transverse_inertia, transverse_inertia]))


def point_body(mass: float, position: FloatArray) -> _Body:
    return _Body(mass=mass, com=np.asarray(position, dtype=float), inertia=np.zeros((3, 3)))


def combine(name: str, bodies: list[_Body]) -> LinkInertia:
    """Lump mass elements into one rigid body (parallel-axis theorem about the joint CoM)."""
    mass = math.fsum(body.mass for body in bodies)
    if mass == 0.0:
        return LinkInertia(name=name, mass=0.0, com=np.zeros(3), inertia=np.zeros((3, 3)))
    com = sum((body.mass * body.com for body in bodies), np.zeros(3)) / mass
    inertia = np.zeros((3, 3))
    for body in bodies:
        offset = body.com - com
        inertia += body.inertia \
            + body.mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    return LinkInertia(name=name, mass=mass, com=com, inertia=inertia)


def link_inertias(robot: RobotDescription) -> tuple[LinkInertia, ...]:
    """One LinkInertia per joint's child link, base to tip."""
    links = []
    for index, joint in enumerate(robot.joints):
        bodies = []
        if index + 1 < robot.dof:
            next_joint = robot.joints[index + 1]
            if joint.tube is not None:
                bodies.append(tube_body(joint, next_joint.mdh.a))
            bodies.append(point_body(next_joint.actuator_mass, next_joint_origin(next_joint)))
        else:
            bodies.append(point_body(robot.tool.mass, np.array(robot.tool.offset)))
            if robot.payload is not None and robot.payload.mass > 0.0:
                bodies.append(_Body(
                    mass=robot.payload.mass,
                    com=np.array(robot.tool.offset) + np.array(robot.payload.center_of_mass),
                    inertia=np.diag(robot.payload.inertia_diagonal)))
        links.append(combine(joint.child_link, bodies))
    return tuple(links)
