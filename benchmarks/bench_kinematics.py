"""Cost of the kinematics per configuration, next to Pinocchio on the same model.

Pinocchio is built from the URDF we generate (the same chain, to 1e-16). Its Python API
takes one configuration per call, so its per-call time is the baseline of both our scalar
and our vectorised (10,000 configurations in one call) rows.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import Row, time_per_call
from kapvik_description import load_description
from kapvik_dynamics.kinematics import Kinematics

BATCH = 10_000
SCALAR_TARGET_US = 10.0       # 'a few microseconds' per scalar call
VECTOR_TARGET_US = 1.0        # per configuration, vectorised


def _row(name: str, value: float, baseline_name: str | None, baseline: float | None,
         target: float) -> Row:
    return Row(name=name, value=value, unit='us/config', baseline_name=baseline_name,
               baseline_value=baseline, target=f'< {target:g} us', met=value < target)


def run() -> list[Row]:
    robot = load_description()
    kinematics = Kinematics(robot)
    rng = np.random.default_rng(0)
    batch = rng.uniform(robot.lower_limits, robot.upper_limits, (BATCH, 4))
    q = batch[0]

    fk_baseline: float | None = None
    jacobian_baseline: float | None = None
    fk_name, jacobian_name = None, None
    try:
        import pinocchio

        from kapvik_description.urdf import generate_urdf
    except ImportError:
        pass
    else:
        model = pinocchio.buildModelFromXML(generate_urdf(robot))
        data = model.createData()
        tool = model.getFrameId(robot.tool_frame)

        def pinocchio_fk() -> None:
            pinocchio.forwardKinematics(model, data, q)
            pinocchio.updateFramePlacements(model, data)

        fk_name = 'pinocchio forwardKinematics + updateFramePlacements'
        fk_baseline = time_per_call(pinocchio_fk)
        jacobian_name = 'pinocchio computeFrameJacobian LOCAL_WORLD_ALIGNED'
        jacobian_baseline = time_per_call(lambda: pinocchio.computeFrameJacobian(
            model, data, q, tool, pinocchio.LOCAL_WORLD_ALIGNED))

    target, pitch = kinematics.tool_position(q), float(kinematics.tool_pitch(q))
    return [
        _row('kinematics FK, all frames (frame_poses), scalar',
             time_per_call(lambda: kinematics.frame_poses(q)), fk_name, fk_baseline,
             SCALAR_TARGET_US),
        _row('kinematics FK, tool position only, scalar',
             time_per_call(lambda: kinematics.tool_position(q)), fk_name, fk_baseline,
             SCALAR_TARGET_US),
        _row(f'kinematics FK, all frames, vectorised over {BATCH}',
             time_per_call(lambda: kinematics.frame_poses(batch)) / BATCH, fk_name,
             fk_baseline, VECTOR_TARGET_US),
        _row('kinematics Jacobian 6x4 (base), scalar',
             time_per_call(lambda: kinematics.jacobian(q)), jacobian_name, jacobian_baseline,
             SCALAR_TARGET_US),
        _row(f'kinematics Jacobian 6x4 (base), vectorised over {BATCH}',
             time_per_call(lambda: kinematics.jacobian(batch)) / BATCH, jacobian_name,
             jacobian_baseline, VECTOR_TARGET_US),
        _row('kinematics closed-form IK, all four branches',
             time_per_call(lambda: kinematics.inverse(target, pitch, include_invalid=True)),
             None, None, 100.0),
    ]


if __name__ == '__main__':
    for row in run():
        baseline = '' if row.baseline_value is None else \
            f'   {row.baseline_name}: {row.baseline_value:.3g} (ratio {row.ratio:.2f})'
        print(f'{row.name:<58}{row.value:>8.3g} {row.unit}{baseline}')
