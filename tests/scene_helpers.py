"""Random rest configurations clear of the scene, for the tests of the planner and the goals."""

from __future__ import annotations

import numpy as np

from kapvik_description import RobotDescription
from kapvik_planner.clearance import ClearanceChecker


def clear_configurations(robot: RobotDescription, checker: ClearanceChecker, count: int,
                         seed: int) -> list[np.ndarray]:
    """count configurations drawn uniformly within the joint limits, kept when clear at rest."""
    rng = np.random.default_rng(seed)
    found: list[np.ndarray] = []
    while len(found) < count:
        q = rng.uniform(robot.lower_limits, robot.upper_limits)
        if checker.check([0.0], q[None, :]).clear:
            found.append(q)
    return found
