"""URDF of the Kapvik arm, generated from the description (config/kapvik.yaml).

The URDF reproduces the MDH chain exactly: each revolute joint's origin is the constant
part of report eq. 2, Rx(alpha) Dx(a) Dz(d) Rz(offset), and it turns about its z axis, so
the child link frame is the MDH frame i and the URDF joint value equals our q (the offset
is folded into the origin's rpy). Inertials come from `mass_model`; the visuals are plain
cylinders (tubes, joint housings) and a sphere (the scoop) so Foxglove shows the arm.

Command line (`make urdf` runs the first)::

    python -m kapvik_description.urdf --write   # regenerate the committed urdf/kapvik.urdf
    python -m kapvik_description.urdf --check   # exit 1 if the committed copy is stale
    python -m kapvik_description.urdf           # print it
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import pathlib
import sys
import xml.etree.ElementTree as ElementTree

import numpy as np
import numpy.typing as npt

from kapvik_description import generated
from kapvik_description.mass_model import LinkInertia, link_inertias, next_joint_origin
from kapvik_description.model import Joint, RobotDescription, load_description, share_directory

FloatArray = npt.NDArray[np.float64]

URDF_FILE = 'kapvik.urdf'
HEADER = (' Generated from config/kapvik.yaml by `make urdf`. Do not edit by hand: edit the '
          'YAML and run `make urdf` again; tests/test_mass_model_urdf.py fails when this copy '
          'is stale. ')   # (no double hyphen: XML comments may not contain one)
HOUSING_RADIUS = 0.03   # m, visual only: joint housing cylinder along the joint axis
HOUSING_LENGTH = 0.06   # m
TOOL_VISUAL_RADIUS = 0.04   # m, visual only: the scoop
MATERIALS = {'tube': '0.75 0.75 0.78 1', 'housing': '0.15 0.15 0.15 1',
             'scoop': '0.85 0.45 0.1 1'}


def urdf_path() -> pathlib.Path:
    """The committed URDF: the installed share folder, or the source tree when editable."""
    return share_directory() / 'urdf' / URDF_FILE


def number(value: float) -> str:
    """Shortest text that reads back as the same double (the URDF must be exact)."""
    value = float(value)
    return '0' if value == 0.0 else repr(value)


def vector_text(values: Sequence[float] | FloatArray) -> str:
    return ' '.join(number(value) for value in values)


def rotation_x(angle: float) -> FloatArray:
    cosine, sine = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, cosine, -sine], [0.0, sine, cosine]])


def rotation_z(angle: float) -> FloatArray:
    cosine, sine = math.cos(angle), math.sin(angle)
    return np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])


def rpy_from_rotation(rotation: npt.ArrayLike) -> FloatArray:
    """Roll, pitch, yaw (rad) of R = Rz(yaw) Ry(pitch) Rx(roll), the ROS and URDF convention.

    Accepts a 3x3 rotation or a 4x4 homogeneous transform. At pitch = +-90 deg only
    roll -+ yaw is defined: yaw is set to 0 there.
    """
    try:
        matrix = np.asarray(rotation, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'rotation must be numeric, got {rotation!r}') from None
    if matrix.shape == (4, 4):
        matrix = matrix[:3, :3]
    if matrix.shape != (3, 3):
        raise ValueError(f'rotation must have shape (3, 3) or (4, 4), got {matrix.shape}')
    if not np.isfinite(matrix).all():
        bad = np.argwhere(~np.isfinite(matrix))[0]
        raise ValueError(f'rotation[{bad[0]}, {bad[1]}] must be finite, '
                         f'got {matrix[tuple(bad)]}')
    if not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-6) or np.linalg.det(matrix) < 0:
        raise ValueError('rotation must be a proper orthonormal matrix')
    cos_pitch = math.hypot(matrix[0, 0], matrix[1, 0])
    pitch = math.atan2(-matrix[2, 0], cos_pitch)
    if cos_pitch < 1e-12:  # pitch = +-90 deg
        return np.array([math.atan2(-matrix[1, 2], matrix[1, 1]), pitch, 0.0])
    return np.array([math.atan2(matrix[2, 1], matrix[2, 2]), pitch,
                     math.atan2(matrix[1, 0], matrix[0, 0])])


def joint_origin(joint: Joint) -> tuple[FloatArray, FloatArray]:
    """xyz and rpy of Rx(alpha) Dx(a) Dz(d) Rz(offset): eq. 2 at q = 0."""
    rotation = rotation_x(joint.mdh.alpha) @ rotation_z(joint.mdh.offset)
    return next_joint_origin(joint), rpy_from_rotation(rotation)


def _sub(parent: ElementTree.Element, tag: str, **attributes: str) -> ElementTree.Element:
    return ElementTree.SubElement(parent, tag, attributes)


def _origin(parent: ElementTree.Element, xyz: Sequence[float] | FloatArray,
            rpy: Sequence[float] | FloatArray = (0.0, 0.0, 0.0)) -> None:
    _sub(parent, 'origin', xyz=vector_text(xyz), rpy=vector_text(rpy))


def _inertial(link: ElementTree.Element, inertia: LinkInertia) -> None:
    inertial = _sub(link, 'inertial')
    _origin(inertial, inertia.com)
    _sub(inertial, 'mass', value=number(inertia.mass))
    tensor = inertia.inertia
    _sub(inertial, 'inertia', ixx=number(tensor[0, 0]), ixy=number(tensor[0, 1]),
         ixz=number(tensor[0, 2]), iyy=number(tensor[1, 1]), iyz=number(tensor[1, 2]),
         izz=number(tensor[2, 2]))


def _cylinder(link: ElementTree.Element, name: str, radius: float, length: float,
              xyz: Sequence[float], rpy: Sequence[float], material: str) -> None:
    visual = _sub(link, 'visual', name=name)
    _origin(visual, xyz, rpy)
    geometry = _sub(visual, 'geometry')
    _sub(geometry, 'cylinder', radius=number(radius), length=number(length))
    _sub(visual, 'material', name=material)


def generate_urdf(robot: RobotDescription) -> str:
    """The URDF text of the arm (deterministic: same description, same bytes)."""
    root = ElementTree.Element('robot', name=robot.name)
    root.append(ElementTree.Comment(HEADER))
    for name, rgba in MATERIALS.items():
        _sub(_sub(root, 'material', name=name), 'color', rgba=rgba)
    _sub(root, 'link', name=robot.base_frame)
    parent = robot.base_frame
    for index, (joint, inertia) in enumerate(zip(robot.joints, link_inertias(robot), strict=True)):
        link = _sub(root, 'link', name=joint.child_link)
        _inertial(link, inertia)
        _cylinder(link, f'{joint.name}_housing', HOUSING_RADIUS, HOUSING_LENGTH,
                  (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 'housing')
        if joint.tube is not None:
            length = robot.joints[index + 1].mdh.a
            _cylinder(link, f'{joint.child_link}_tube', joint.tube.outer_radius, length,
                      (length / 2.0, 0.0, 0.0), (0.0, math.pi / 2.0, 0.0), 'tube')
        if index == robot.dof - 1:
            visual = _sub(link, 'visual', name='scoop')
            _origin(visual, robot.tool.offset)
            _sub(_sub(visual, 'geometry'), 'sphere', radius=number(TOOL_VISUAL_RADIUS))
            _sub(visual, 'material', name='scoop')
        element = _sub(root, 'joint', name=joint.name, type='revolute')
        xyz, rpy = joint_origin(joint)
        _origin(element, xyz, rpy)
        _sub(element, 'parent', link=parent)
        _sub(element, 'child', link=joint.child_link)
        _sub(element, 'axis', xyz='0 0 1')
        _sub(element, 'limit', lower=number(joint.lower), upper=number(joint.upper),
             effort=number(robot.torque_limits[index]),
             velocity=number(robot.velocity_limits[index]))
        parent = joint.child_link
    _sub(root, 'link', name=robot.tool_frame)
    tool_joint = _sub(root, 'joint', name=f'{robot.tool_frame}_joint', type='fixed')
    _origin(tool_joint, robot.tool.offset)
    _sub(tool_joint, 'parent', link=parent)
    _sub(tool_joint, 'child', link=robot.tool_frame)
    ElementTree.indent(root, space='  ')
    return ('<?xml version="1.0"?>\n' + ElementTree.tostring(root, encoding='unicode') + '\n')


def main(argv: Sequence[str] | None = None) -> int:
    return generated.run(argv, prog='python -m kapvik_description.urdf',
                         description='Generate the Kapvik URDF from kapvik.yaml.',
                         files=lambda: {urdf_path(): generate_urdf(load_description())},
                         target='make urdf')


if __name__ == '__main__':
    sys.exit(main())
