"""Cost of the dynamics and of one plant step, next to Pinocchio (and Robotics Toolbox).

Three groups of rows, all measured in the same run on the same state:
- our numpy Newton-Euler per call site against the Pinocchio algorithm doing the same job
  (rnea, crba, computeCoriolisMatrix, nonLinearEffects, computeGeneralizedGravity, aba);
  AUTO_BACKENDS in kapvik_dynamics.dynamics records which one wins;
- the public ArmDynamics API with backend='auto' (input validation and friction included):
  what the controller and the planner pay, with the 20 us target on the controller's fast
  path inverse_dynamics;
- one 1 ms plant step (RK4, stick-slip) in its three regimes, against four bare ABA calls;
  and one 10 ms control tick, advance(10 ms), with smooth_step = 10 ms against None (one
  RK4 step of 10 ms instead of ten of 1 ms while no event happens: every joint sliding,
  or J1 and J4 locked by friction while J2 and J3 slide, the mixed regime of the real
  motions, with the breakaway test at the block's two ends; held at rest, one breakaway
  test per advance instead of one per step, whatever smooth_step).
Robotics Toolbox for Python is measured when it is importable (it is not a dependency:
install it in a separate venv to compare); otherwise its rows are skipped with a note.
"""

from __future__ import annotations

import math
import time

import numpy as np

from benchmarks.common import Row, time_per_call
from kapvik_description import RobotDescription, load_description
from kapvik_dynamics.dynamics import ArmDynamics
from kapvik_dynamics.plant import ArmPlant

TARGET_US = 20.0   # controller fast path per tick, plant step
STATE = (np.array([0.3, -0.6, 1.1, -0.4]), np.array([0.05, -0.1, 0.12, 0.08]),
         np.array([0.004, -0.003, 0.005, 0.002]))   # rad, rad/s, rad/s^2: a moving arm


def _row(name: str, value: float, baseline_name: str | None = None,
         baseline: float | None = None, target: float | None = None) -> Row:
    return Row(name=name, value=value, unit='us/call', baseline_name=baseline_name,
               baseline_value=baseline, target=None if target is None else f'< {target:g} us',
               met=None if target is None else value < target)


def _plant_tick_cost(robot: RobotDescription, dynamics: ArmDynamics,
                     velocities: np.ndarray, *, smooth_step: float | None = None,
                     calls_per_tick: int = 1, seconds: float = 2.0, repeats: int = 5
                     ) -> tuple[float, bool]:
    """Best-of-repeats us per 10 ms control tick, advance(10 ms) as the plant node does in
    lockstep (calls_per_tick 10: ten advance(1 ms), the step-by-step cost), for a few
    simulated seconds from a fresh plant each time, and whether the plant stayed in its
    regime. The command G + F(qd) keeps the moving joints moving (off the stops) and holds
    the resting ones."""
    q, _, _ = STATE
    torque = dynamics.gravity_torque(q) + dynamics.friction_torque(velocities)
    best, kept = math.inf, True
    for _ in range(repeats):
        plant = ArmPlant(robot, dynamics, initial_positions=q, initial_velocities=velocities,
                         smooth_step=smooth_step)
        plant.set_command(torque)
        period = 10 * plant.step / calls_per_tick
        calls = round(seconds / period)
        start = time.perf_counter()
        for _ in range(calls):
            plant.advance(period)
        best = min(best, (time.perf_counter() - start) / (calls / calls_per_tick))
        kept = kept and bool(np.all((plant.velocities != 0.0) == (velocities != 0.0)))
    return best * 1e6, kept


def _plant_rows(robot: RobotDescription, dynamics: ArmDynamics, floor: float) -> list[Row]:
    """The 1 ms step (advance(10 ms) / 10, smooth_step None) in its three regimes against
    the RK4 floor, then the 10 ms tick with smooth_step = 10 ms against None."""
    regimes = (   # (the step row's name, the tick row's, the initial velocities)
        ('every joint moving', 'all moving', np.array([0.05, -0.05, 0.05, 0.05])),
        ('J1 and J4 at rest (stick test each step)', 'J1, J4 locked, others sliding',
         np.array([0.0, -0.05, 0.05, 0.0])),
        ('all at rest and held by friction', 'all at rest', np.zeros(4)))

    def note(*kept: bool) -> str:
        return '' if all(kept) else ' (left its regime: not representative)'
    step_rows, tick_rows = [], []
    for regime, short, velocities in regimes:
        fine, fine_kept = _plant_tick_cost(robot, dynamics, velocities)
        smooth, smooth_kept = _plant_tick_cost(robot, dynamics, velocities, smooth_step=0.01)
        step_rows.append(_row(f'ArmPlant 1 ms step (RK4), {regime}{note(fine_kept)}',
                              fine / 10.0, 'pinocchio aba x 4 (the RK4 floor)', floor,
                              TARGET_US))
        sliding = bool(velocities.any())   # all at rest: held, whatever smooth_step
        tick_rows.append(Row(
            name=f'ArmPlant advance(10 ms), smooth 10 ms: {short}'
                 f'{note(fine_kept, smooth_kept)}', value=smooth,
            unit='us/call', baseline_name='smooth_step None',
            baseline_value=fine, target='< 1/5 of baseline' if sliding else None,
            met=smooth < fine / 5.0 if sliding else None))
    # held at rest (the last regime): its steps are counted, not integrated; against ten
    # advance(1 ms), where no step can be skipped (a breakaway test per step, as before)
    held, held_kept = fine, fine_kept
    stepped, stepped_kept = _plant_tick_cost(robot, dynamics, np.zeros(4), calls_per_tick=10)
    tick_rows.append(Row(
        name=f'ArmPlant advance(10 ms), smooth None: all at rest, held'
             f'{note(held_kept, stepped_kept)}', value=held, unit='us/call',
        baseline_name='10 x advance(1 ms) (a breakaway test per step)',
        baseline_value=stepped, target='< 1/5 of baseline', met=held < stepped / 5.0))
    return step_rows + tick_rows


def _pinocchio_rows(robot: RobotDescription, numpy_dynamics: ArmDynamics) -> list[Row]:
    try:
        import pinocchio

        from kapvik_dynamics.pinocchio_model import build_pinocchio_model
    except ImportError:
        return [Row('pinocchio not importable: its rows are skipped', math.nan, 'note')]
    q, qd, qdd = STATE
    tau = numpy_dynamics.inverse_dynamics(q, qd, qdd)
    model = build_pinocchio_model(robot)
    data = model.createData()
    kernel = numpy_dynamics.kernel   # the unchecked numpy kernel: the algorithm alone
    pairs = [
        ('numpy NE: rnea', lambda: kernel.rnea(q, qd, qdd, True, None),
         'pinocchio rnea', lambda: pinocchio.rnea(model, data, q, qd, qdd)),
        ('numpy NE: M by columns (eq. 15), one batched pass', lambda: kernel.mass_matrix(q),
         'pinocchio crba', lambda: pinocchio.crba(model, data, q)),
        ('numpy NE: C (Christoffel by polarisation), one batched pass',
         lambda: kernel.coriolis_matrix(q, qd),
         'pinocchio computeCoriolisMatrix',
         lambda: pinocchio.computeCoriolisMatrix(model, data, q, qd)),
        ('numpy NE: C qd', lambda: kernel.coriolis_torque(q, qd),
         'pinocchio nonLinearEffects', lambda: pinocchio.nonLinearEffects(model, data, q, qd)),
        ('numpy NE: G', lambda: kernel.gravity_torque(q),
         'pinocchio computeGeneralizedGravity',
         lambda: pinocchio.computeGeneralizedGravity(model, data, q)),
        ('numpy NE: forward dynamics (M and h in one pass, solve)',
         lambda: kernel.forward_dynamics(q, qd, tau),
         'pinocchio aba', lambda: pinocchio.aba(model, data, q, qd, tau)),
    ]
    rows = []
    for name, ours, baseline_name, baseline in pairs:
        rows.append(_row(name, time_per_call(ours), baseline_name, time_per_call(baseline)))
    auto = ArmDynamics(robot)
    reference = ArmDynamics(robot, backend='numpy')
    api = [
        ('ArmDynamics.inverse_dynamics, auto: the controller fast path',
         lambda: auto.inverse_dynamics(q, qd, qdd), 'pinocchio rnea',
         lambda: pinocchio.rnea(model, data, q, qd, qdd), TARGET_US),
        ('ArmDynamics.mass_matrix, auto', lambda: auto.mass_matrix(q), 'pinocchio crba',
         lambda: pinocchio.crba(model, data, q), None),
        ('ArmDynamics.coriolis_matrix, auto', lambda: auto.coriolis_matrix(q, qd),
         'pinocchio computeCoriolisMatrix',
         lambda: pinocchio.computeCoriolisMatrix(model, data, q, qd), None),
        ('ArmDynamics.coriolis_torque, auto', lambda: auto.coriolis_torque(q, qd),
         'pinocchio nonLinearEffects', lambda: pinocchio.nonLinearEffects(model, data, q, qd),
         None),
        ('ArmDynamics.gravity_torque, auto', lambda: auto.gravity_torque(q),
         'pinocchio computeGeneralizedGravity',
         lambda: pinocchio.computeGeneralizedGravity(model, data, q), None),
        ('ArmDynamics.friction_torque', lambda: auto.friction_torque(qd), None, None, None),
        ('ArmDynamics.forward_dynamics, auto', lambda: auto.forward_dynamics(q, qd, tau),
         'pinocchio aba', lambda: pinocchio.aba(model, data, q, qd, tau), None),
        # the plant's deck load, every period with publish_loads
        ('ArmDynamics.base_wrench, auto', lambda: auto.base_wrench(q, qd, qdd),
         'the same on the numpy NE', lambda: reference.base_wrench(q, qd, qdd), None),
    ]
    for api_name, call, api_baseline_name, api_baseline, target in api:
        rows.append(_row(api_name, time_per_call(call), api_baseline_name,
                         None if api_baseline is None else time_per_call(api_baseline), target))

    def four_abas() -> None:
        for _ in range(4):
            pinocchio.aba(model, data, q, qd, tau)

    return rows + _plant_rows(robot, auto, time_per_call(four_abas))


def _toolbox_rows(robot: RobotDescription, numpy_dynamics: ArmDynamics,
                  auto: ArmDynamics) -> list[Row]:
    try:
        import roboticstoolbox
    except ImportError:
        return [Row('roboticstoolbox-python not importable: its rows are skipped (install it '
                    'in a separate venv to compare)', math.nan, 'note')]
    from kapvik_description.mass_model import link_inertias
    links = []
    for joint, inertia in zip(robot.joints, link_inertias(robot), strict=True):
        links.append(roboticstoolbox.RevoluteMDH(
            a=joint.mdh.a, alpha=joint.mdh.alpha, d=joint.mdh.d, offset=joint.mdh.offset,
            m=inertia.mass, r=inertia.com, I=inertia.inertia, Jm=robot.motor.rotor_inertia,
            G=joint.gear_ratio, B=0.0, Tc=[0.0, 0.0]))
    arm = roboticstoolbox.DHRobot(links, name=robot.name, gravity=[0.0, 0.0, -robot.gravity])
    q, qd, qdd = STATE
    # the toolbox model has no friction (Tc = 0): compare with our friction-free terms
    friction = auto.friction_torque(qd)
    tau = auto.inverse_dynamics(q, qd, qdd) - friction
    kernel = numpy_dynamics.kernel
    pairs = [   # (ours, what it costs us, the toolbox's call, what it costs the toolbox)
        ('numpy NE: inverse dynamics without friction', lambda: kernel.inverse_dynamics(
            q, qd, qdd), 'roboticstoolbox rne_python', lambda: arm.rne_python(q, qd, qdd)),
        ('ArmDynamics.inverse_dynamics - F, auto',
         lambda: auto.inverse_dynamics(q, qd, qdd) - friction,
         'roboticstoolbox rne (C)', lambda: arm.rne(q, qd, qdd)),
        ('ArmDynamics.mass_matrix, auto', lambda: auto.mass_matrix(q),
         'roboticstoolbox inertia', lambda: arm.inertia(q)),
        ('ArmDynamics.coriolis_matrix, auto', lambda: auto.coriolis_matrix(q, qd),
         'roboticstoolbox coriolis', lambda: arm.coriolis(q, qd)),
        ('ArmDynamics.gravity_torque, auto', lambda: auto.gravity_torque(q),
         'roboticstoolbox gravload', lambda: arm.gravload(q)),
        ('ArmDynamics.forward_dynamics (tau + F), auto',
         lambda: auto.forward_dynamics(q, qd, tau + friction),
         'roboticstoolbox accel', lambda: arm.accel(q, qd, tau)),
    ]
    rows = []
    for name, ours, toolbox_name, toolbox in pairs:
        try:
            cost = time_per_call(toolbox, min_time=0.1)
            difference = np.max(np.abs(np.asarray(toolbox()) - ours())) \
                / np.max(np.abs(ours()))
        except Exception as error:   # a toolbox version without that call: say so
            rows.append(Row(f'{toolbox_name}: failed ({type(error).__name__}: {error})',
                            math.nan, 'note'))
            continue
        rows.append(_row(name, time_per_call(ours), toolbox_name, cost))
        rows.append(Row(f'{toolbox_name} vs {name}: max difference / max |ours|',
                        float(difference), 'relative'))
    return rows


def run() -> list[Row]:
    robot = load_description()
    numpy_dynamics = ArmDynamics(robot, backend='numpy')
    return _pinocchio_rows(robot, numpy_dynamics) \
        + _toolbox_rows(robot, numpy_dynamics, ArmDynamics(robot))
