"""Pinocchio model of the Kapvik arm, built from the same description as our Newton-Euler.

The model is parsed from `generate_urdf(robot)` (so it sees exactly the URDF we publish),
then given what a URDF cannot carry: `armature` = G^2 Jm, the reflected rotor inertia on
the diagonal of M (report sec. 5.2), and gravity from the description (Mars by default),
as a vector in the base frame that the rover's attitude turns (robot.gravity_vector).
Pinocchio's rnea, crba and aba include the armature; it has no Coulomb friction, which
stays ours to add (kapvik_dynamics.dynamics).
"""

from __future__ import annotations

import numpy as np
import pinocchio

from kapvik_description.model import RobotDescription
from kapvik_description.urdf import generate_urdf


def build_pinocchio_model(robot: RobotDescription, *, mass_scale: float = 1.0
                          ) -> pinocchio.Model:
    """A fresh pinocchio.Model of the arm; mass_scale multiplies every link mass and inertia."""
    if not np.isfinite(mass_scale) or mass_scale <= 0.0:
        raise ValueError(f'mass_scale must be a finite number > 0, got {mass_scale!r}')
    model = pinocchio.buildModelFromXML(generate_urdf(robot))
    if tuple(model.names[1:]) != robot.joint_names:
        raise ValueError(f'URDF joints {tuple(model.names[1:])} do not match the description '
                         f'{robot.joint_names}')
    if mass_scale != 1.0:
        for index in range(1, model.njoints):
            inertia = model.inertias[index]
            model.inertias[index] = pinocchio.Inertia(
                inertia.mass * mass_scale, inertia.lever, inertia.inertia * mass_scale)
    model.armature = np.array(robot.reflected_inertia)
    model.gravity.linear = np.array(robot.gravity_vector)
    return model


def tool_frame_id(model: pinocchio.Model, tool_frame: str | None = None) -> int:
    """Id of the tool frame: the named one, or the last frame (generate_urdf writes it last)."""
    if tool_frame is not None:
        if not model.existFrame(tool_frame):
            raise ValueError(f'the model has no frame {tool_frame!r}')
        return int(model.getFrameId(tool_frame))
    frame_id: int = model.nframes - 1
    if model.frames[frame_id].type != pinocchio.FrameType.BODY:
        raise ValueError(f'the last frame {model.frames[frame_id].name!r} is not a body frame; '
                         'name the tool frame explicitly')
    return frame_id
