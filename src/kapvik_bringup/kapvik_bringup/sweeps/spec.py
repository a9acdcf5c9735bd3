"""The sweep spec: a YAML file naming the scenarios and the dimensions to combine, as a grid
(every combination) or as N random draws per scenario:

    name: robustness
    scenarios: all                  # every scenario, or a list of scenario and mission names
    description: null               # a description YAML, relative to the spec (null: installed)
    combine: random                 # grid (default) or random
    runs: 100                       # random: draws per scenario
    draw_seed: 1                    # random: seed of the draws
    dimensions:
      seed: [1, 2, 3]               # encoder noise seed
      mass_scale: [0.9, 1.1]        # uniform plant scales (sim --mass-scale / --friction-scale)
      friction_scale: {low: 0.9, high: 1.1}   # random only: a uniform range
      kp: [100.0]                   # controller gains
      kv: [20.0]
      encoder_noise_deg: [0.025]
      sample_mass: [0.07, 0.14, 0.28]  # kg in the scoop (sim --sample-mass)
      mismatch: {spread: 0.1, draws: 100}     # per-joint factors within +-spread; grid:
                                              # draws 1..N, random: a draw per run
      cases:                        # grid: points of several parameters, one dimension
        - {mass_scale: 1.1, friction_scale: 1.1}
      node_parameters:              # any node parameters, as a params file per run
        - {controller_node: {acceleration_noise: 2.0e-3, disturbance_drift: 6.0e-4}}

The dimensions and the `kapvik sim` flags they become are the table
kapvik_bringup.sweeps.dimensions.DIMENSIONS. A grid combines the dimensions in the order
written, the first outermost, the scenario innermost; the engine starts the runs in that
order, so a sweep stopped early has covered the first values of the first dimension (put
the seeds first for a table of fewer seeds). A mission (sample_return) is named like a
scenario: its run is `kapvik sim MISSION`, the whole sortie.

Pure: no Dask, no ROS; load_spec reads the spec and, without scenario names, the
description.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import itertools
import pathlib
from typing import Any

import numpy as np
import yaml

from kapvik_bringup.sweeps.dimensions import (
    DIMENSIONS,
    SCALAR_DIMENSIONS,
    Fields,
    RunParameters,
    SpecError,
)
from kapvik_description import yaml_io

COMBINE_MODES = ('grid', 'random')
SPEC_KEYS = ('name', 'scenarios', 'description', 'combine', 'runs', 'draw_seed',
             'dimensions')
# What `dimensions:` may name: the table's, and cases (several of its scalars at once).
DIMENSION_NAMES = (*DIMENSIONS, 'cases')


@dataclass(frozen=True)
class SweepSpec:
    name: str
    scenarios: tuple[str, ...]         # scenario and mission names
    combine: str
    runs: tuple[RunParameters, ...]
    description: pathlib.Path | None   # None: the installed description


def load_spec(path: pathlib.Path, scenario_names: Sequence[str] | None = None,
              mission_names: Sequence[str] = ()) -> SweepSpec:
    """Read and expand a spec; the scenario and mission names default to those of its
    description."""
    try:
        document = yaml_io.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise SpecError(f'{path}: {error}') from None
    if scenario_names is None:
        from kapvik_description import DescriptionError, load_description

        description = document.get('description') if isinstance(document, Mapping) else None
        try:
            robot = load_description(None if not isinstance(description, str)
                                     else path.parent / description)
        except DescriptionError as error:
            raise SpecError(f'description: {error}') from None
        scenario_names, mission_names = robot.scenario_names, robot.mission_names
    return parse_spec(document, scenario_names, base=path.parent, mission_names=mission_names)


def parse_spec(document: Any, scenario_names: Sequence[str],
               base: pathlib.Path = pathlib.Path('.'),
               mission_names: Sequence[str] = ()) -> SweepSpec:
    """A validated spec with its runs expanded (the names: of the description)."""
    if not isinstance(document, Mapping):
        raise SpecError('a sweep spec must be a mapping')
    unknown = set(document) - set(SPEC_KEYS)
    if unknown:
        raise SpecError(f'unknown keys {sorted(unknown)}')
    name = document.get('name', 'sweep')
    if not isinstance(name, str) or not name or '/' in name:
        raise SpecError(f'name must be a file-name-like string, got {name!r}')
    scenarios = _scenarios(document.get('scenarios', 'all'), scenario_names, mission_names)
    combine = document.get('combine', 'grid')
    if combine not in COMBINE_MODES:
        raise SpecError(f'combine must be one of {COMBINE_MODES}, got {combine!r}')
    dimensions = document.get('dimensions') or {}
    if not isinstance(dimensions, Mapping) or set(dimensions) - set(DIMENSION_NAMES):
        raise SpecError(f'dimensions must map some of {DIMENSION_NAMES} to values, got '
                        f'{dimensions!r}')
    description = document.get('description')
    if description is not None and not isinstance(description, str):
        raise SpecError(f'description must be a path, got {description!r}')
    if combine == 'grid':
        if 'runs' in document or 'draw_seed' in document:
            raise SpecError('runs and draw_seed are for combine: random')
        runs = _grid(scenarios, dimensions)
    else:
        runs = _random(scenarios, dimensions, *_draw_settings(document))
    return SweepSpec(name=name, scenarios=scenarios, combine=combine, runs=tuple(runs),
                     description=None if description is None
                     else (base / description).resolve())


def _scenarios(value: Any, scenarios: Sequence[str],
               missions: Sequence[str]) -> tuple[str, ...]:
    """The names to run; 'all' is every scenario (a mission is named)."""
    names = list(scenarios) if value == 'all' else value
    if isinstance(names, str):
        names = [names]
    if not isinstance(names, list) or not names \
            or not all(isinstance(item, str) for item in names):
        raise SpecError(f"scenarios must be 'all' or a list of names, got {value!r}")
    known = [*scenarios, *missions]
    missing = [item for item in names if item not in known]
    if missing:
        raise SpecError(f'unknown scenarios {missing}; known: {", ".join(known)}')
    return tuple(names)


def _draw_settings(document: Mapping[str, Any]) -> tuple[int, int]:
    """combine: random's (runs per scenario, draw seed)."""
    count = document.get('runs')
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise SpecError(f'combine: random needs runs (draws per scenario) >= 1, '
                        f'got {count!r}')
    draw_seed = document.get('draw_seed', 0)
    if isinstance(draw_seed, bool) or not isinstance(draw_seed, int):
        raise SpecError(f'draw_seed must be an integer, got {draw_seed!r}')
    return count, draw_seed


def _cases(value: Any) -> list[Fields]:
    if not isinstance(value, list) or not value:
        raise SpecError(f'dimensions.cases must be a non-empty list of mappings, got {value!r}')
    result = []
    for index, case in enumerate(value):
        if not isinstance(case, Mapping) or not case or set(case) - set(SCALAR_DIMENSIONS):
            raise SpecError(f'dimensions.cases[{index}] must map some of '
                            f'{tuple(SCALAR_DIMENSIONS)} to values, got {case!r}')
        points: Fields = {}
        for name, item in case.items():
            [field] = SCALAR_DIMENSIONS[name].fields
            points[field] = SCALAR_DIMENSIONS[name].value(item)
        result.append(points)
    return result


def _grid(scenarios: Sequence[str], dimensions: Mapping[str, Any]) -> list[RunParameters]:
    """Every combination, the dimensions in the order written (the first outermost), the
    scenario innermost."""
    axes: list[list[Fields]] = []
    for name, value in dimensions.items():
        if name == 'cases':
            cases = _cases(value)
            clash = {key for case in value for key in case} & set(dimensions)
            if clash:
                raise SpecError(f'{sorted(clash)} are both a dimension and in cases')
            axes.append(cases)
        else:
            axes.append(DIMENSIONS[name].grid(value))
    axes.append([{'scenario': scenario} for scenario in scenarios])
    runs = []
    for combination in itertools.product(*axes):
        fields: Fields = {}
        for part in combination:
            fields.update(part)
        runs.append(RunParameters(**fields))
    return runs


def _random(scenarios: Sequence[str], dimensions: Mapping[str, Any], count: int,
            draw_seed: int) -> list[RunParameters]:
    """count runs per scenario, each dimension drawn in the order of DIMENSIONS."""
    if 'cases' in dimensions:
        raise SpecError('dimensions.cases is for combine: grid')
    draws = [dimension.sampler(dimensions[name]) for name, dimension in DIMENSIONS.items()
             if name in dimensions]
    generator = np.random.default_rng(draw_seed)
    runs = []
    for scenario in scenarios:
        for _ in range(count):
            fields: Fields = {'scenario': scenario}
            for draw in draws:
                fields.update(draw(generator))
            runs.append(RunParameters(**fields))
    return runs
