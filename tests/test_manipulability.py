"""Yoshikawa's manipulability of the reduced Jacobian (tool position and pitch, 4x4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_dynamics.kinematics import Kinematics

STEP = 1e-6   # rad, central differences


def numerical_reduced_jacobian(kinematics: Kinematics, q: np.ndarray) -> np.ndarray:
    """d(x, y, z, pitch)/dq by central differences of the forward kinematics."""
    columns = []
    for joint in range(4):
        step = np.zeros(4)
        step[joint] = STEP
        plus, minus = q + step, q - step
        position = (kinematics.tool_position(plus) - kinematics.tool_position(minus)) / (2 * STEP)
        pitch = math.remainder(float(kinematics.tool_pitch(plus))
                               - float(kinematics.tool_pitch(minus)), 2 * math.pi) / (2 * STEP)
        columns.append(np.append(position, pitch))
    return np.array(columns).T


def test_manipulability_is_the_product_of_the_singular_values(robot: RobotDescription) -> None:
    kinematics = Kinematics(robot)
    rng = np.random.default_rng(11)
    configurations = [np.array(config.positions) for config in robot.configurations]
    configurations += list(rng.uniform(robot.lower_limits, robot.upper_limits, (50, 4)))
    for q in configurations:
        singular_values = np.linalg.svd(numerical_reduced_jacobian(kinematics, q),
                                        compute_uv=False)
        # sqrt(det(J J^T)) = product of the singular values = |det J| for a square J
        assert kinematics.manipulability(q) == pytest.approx(float(np.prod(singular_values)),
                                                             rel=1e-6, abs=1e-9)


def test_manipulability_along_the_sortie(robot: RobotDescription) -> None:
    kinematics = Kinematics(robot)
    measure = {name: float(kinematics.manipulability(robot.configuration(name).positions))
               for name in robot.configuration_names}
    # stowage is folded (theta_3 = 180 deg): singular
    assert measure['stowage'] == pytest.approx(0.0, abs=1e-12)
    # the wrist does not change it (its axis is parallel to the elbow's)
    assert measure['scoop'] == pytest.approx(measure['sample_retrieval'], rel=1e-12)
    assert measure['dump'] == pytest.approx(measure['sample_transfer'], rel=1e-12)
    # the working poses are well clear of the warning threshold, below the best L1 L2 (L1+L2)
    best = robot.joints[2].mdh.a * robot.joints[3].mdh.a \
        * (robot.joints[2].mdh.a + robot.joints[3].mdh.a)
    for name in ('sample_retrieval', 'sample_transfer'):
        assert robot.planning.manipulability_warning < measure[name] < best
