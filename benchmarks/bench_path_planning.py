"""The path planner over seeded random pairs of rest configurations, next to the default
fold-turn-unfold route of the same pairs.

Pairs: configurations drawn uniformly within the joint limits, kept when clear of the scene
at rest, two at a time. Per pair: the planner's plan (direct, else OMPL), re-checked for
clearance at the control rate (a failure or a refusal counts against it), its duration, the
default route's duration (planning.default_route, the baseline measured in the same run) and
the planning time (wall, validation included).
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import Row
from kapvik_description import load_description
from kapvik_planner.path_planning import DIRECT, PLANNED, PathPlanner, PathPlanningError
from kapvik_planner.planning import default_route

PAIRS = 200
SEED = 22
DURATION_TARGET = 0.5   # planned duration / default route duration, median over the pairs


def random_pairs(planner: PathPlanner, count: int, seed: int) -> list[tuple[np.ndarray,
                                                                            np.ndarray]]:
    robot, checker = planner.robot, planner.checker
    rng = np.random.default_rng(seed)
    clear: list[np.ndarray] = []
    while len(clear) < 2 * count:
        q = rng.uniform(robot.lower_limits, robot.upper_limits)
        if checker.check([0.0], q[None, :]).clear:
            clear.append(q)
    return list(zip(clear[0::2], clear[1::2], strict=True))


def run() -> list[Row]:
    robot = load_description()
    planner = PathPlanner(robot)
    checker = planner.checker
    durations, baselines, planning_times, kinds = [], [], [], []
    failures = refusals = 0
    for start, goal in random_pairs(planner, PAIRS, SEED):
        try:
            result = planner.plan(start, goal)
        except PathPlanningError:
            refusals += 1
            continue
        times, q, _, _ = result.plan.sample_at_rate(robot.control.rate)
        failures += not checker.check(times, q).clear
        durations.append(result.duration)
        baselines.append(sum(default_route(robot, start, goal).segment_times))
        planning_times.append(result.planning_time)
        kinds.append(result.kind)
    median = float(np.median(durations))
    baseline = float(np.median(baselines))
    ratio = median / baseline
    planned = [time for time, kind in zip(planning_times, kinds, strict=True)
               if kind == PLANNED]
    return [
        Row(name=f'path planner: plans failing the {robot.control.rate:g} Hz clearance check',
            value=float(failures), unit=f'of {PAIRS}', target='0', met=failures == 0),
        Row(name='path planner: pairs refused (no clear plan)', value=float(refusals),
            unit=f'of {PAIRS}', target='0', met=refusals == 0),
        Row(name='path planner: direct / OMPL-planned motions',
            value=float(kinds.count(DIRECT)), unit=f'direct, {len(planned)} OMPL'),
        Row(name='path planner: median planned duration', value=median, unit='s',
            baseline_name='default fold-turn-unfold route, median', baseline_value=baseline,
            target=f'ratio <= {DURATION_TARGET:g}', met=ratio <= DURATION_TARGET),
        Row(name='path planner: planning time per motion, median',
            value=float(np.median(planning_times)), unit='s/motion'),
        Row(name='path planner: planning time per motion, p95',
            value=float(np.percentile(planning_times, 95)), unit='s/motion'),
        Row(name='path planner: planning time per OMPL-planned motion, median',
            value=float(np.median(planned)) if planned else 0.0, unit='s/motion'),
    ]
