"""One run of a sweep, and the dimensions a spec may sweep.

RunParameters holds a run's `kapvik sim` options. DIMENSIONS is the one table of what a
spec's `dimensions:` may name: each entry maps a dimension to the RunParameters fields it
sets, the `kapvik sim` flags those fields become, how a grid lists its values and how
combine: random draws one. A new dimension is a RunParameters field and one entry here.

Pure: no Dask, no ROS, no files.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import dataclasses
from dataclasses import dataclass
import hashlib
import json
import math
from typing import Any, Protocol

import numpy as np


class SpecError(ValueError):
    """The sweep spec is malformed; the message names the field."""


ParameterValue = bool | int | float | str
NodeParameter = tuple[str, str, ParameterValue]   # (node, parameter, value)
Fields = dict[str, Any]                            # RunParameters field -> value
Draw = Callable[[np.random.Generator], Fields]

# The fields in every run key, at their defaults too: stored results are matched by these
# keys. Any other field enters a run's key only where the run sets it off its default, so
# that a new field leaves the keys of the runs that do not use it as they were.
KEYED_AT_DEFAULT = ('scenario', 'seed', 'mass_scale', 'friction_scale', 'kp', 'kv',
                    'encoder_noise_deg', 'sample_mass', 'mismatch_spread', 'mismatch_seed',
                    'node_parameters')


@dataclass(frozen=True)
class RunParameters:
    """One run of a sweep: `kapvik sim` options; None leaves the description's value."""

    scenario: str                      # a scenario or a mission of the description
    seed: int = 1
    mass_scale: float = 1.0
    friction_scale: float = 1.0
    kp: float | None = None
    kv: float | None = None
    encoder_noise_deg: float | None = None
    sample_mass: float | None = None   # kg (sim --sample-mass); None: as kapvik sim
    mismatch_spread: float = 0.0
    mismatch_seed: int | None = None   # None: no per-joint mismatch
    # (node, parameter, value) triples, sorted: a params file for the run's nodes
    node_parameters: tuple[NodeParameter, ...] = ()
    slope: float | None = None         # deg, the rover's tilt (sim --tilt); None: level
    heading: float | None = None       # deg, the slope's downhill direction (None: 0)
    timing: str | None = None          # the planner's (sim --timing); None: its default
    torque_margin: float | None = None   # time_optimal's reserve (sim --margin)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'node_parameters', tuple(sorted(
            (node, name, value) for node, name, value in self.node_parameters)))

    def as_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values['node_parameters'] = [list(entry) for entry in self.node_parameters]
        return values

    def params_file(self) -> dict[str, Any]:
        """The ROS 2 params file document of node_parameters."""
        document: dict[str, Any] = {}
        for node, name, value in self.node_parameters:
            document.setdefault(node, {'ros__parameters': {}})['ros__parameters'][name] = value
        return document

    def key(self, salt: str = '') -> str:
        """The run's identity: a hash of its parameters and of salt (the description)."""
        values = self.as_dict()
        keyed = {field.name: values[field.name] for field in dataclasses.fields(self)
                 if field.name in KEYED_AT_DEFAULT
                 or getattr(self, field.name) != field.default}
        text = json.dumps({'parameters': keyed, 'salt': salt}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def sim_arguments(self) -> list[str]:
        """`kapvik sim` arguments after the scenario, in the order of DIMENSIONS."""
        return [argument for dimension in DIMENSIONS.values()
                for argument in dimension.arguments(self)]


class Dimension(Protocol):
    """What a spec may sweep: the RunParameters fields it sets and the flags they become."""

    @property
    def name(self) -> str:
        """The key under the spec's `dimensions:`."""

    @property
    def fields(self) -> tuple[str, ...]:
        """The RunParameters fields it sets."""

    def grid(self, value: Any) -> list[Fields]:
        """The points of a grid from the spec's value: the fields each point sets."""

    def sampler(self, value: Any) -> Draw:
        """combine: random: checks the spec's value, returns a draw of one run's fields."""

    def arguments(self, run: RunParameters) -> list[str]:
        """The `kapvik sim` arguments of the run's fields."""


@dataclass(frozen=True)
class Scalar:
    """One value per run, to one RunParameters field and one `kapvik sim` flag.

    In a grid a list of values; in combine: random a list to choose from uniformly or, for
    numbers, {low, high} drawn uniformly (integers inclusive). A field at None passes no flag.
    """

    name: str
    kind: type[int] | type[float] | type[str]
    flag: str
    field: str | None = None           # None: the field of the dimension's name
    choices: tuple[str, ...] = ()      # a str dimension's allowed values (empty: any)

    @property
    def fields(self) -> tuple[str, ...]:
        return (self.field or self.name,)

    def value(self, item: Any) -> Any:
        """One checked value of the dimension (cases use this too)."""
        if self.kind is str:
            if not isinstance(item, str) or not item \
                    or (self.choices and item not in self.choices):
                allowed = f'one of {self.choices}' if self.choices else 'a non-empty string'
                raise SpecError(f'dimensions.{self.name}: {item!r} is not {allowed}')
            return item
        if isinstance(item, bool) or not isinstance(item, (int, float)) \
                or (self.kind is int and not isinstance(item, int)) or not math.isfinite(item):
            what = 'an integer' if self.kind is int else 'a number'
            raise SpecError(f'dimensions.{self.name}: {item!r} is not {what}')
        return self.kind(item)

    def values(self, value: Any) -> list[Any]:
        if not isinstance(value, list) or not value:
            raise SpecError(f'dimensions.{self.name} must be a non-empty list, got {value!r}')
        return [self.value(item) for item in value]

    def grid(self, value: Any) -> list[Fields]:
        [field] = self.fields
        return [{field: item} for item in self.values(value)]

    def sampler(self, value: Any) -> Draw:
        [field] = self.fields
        if isinstance(value, Mapping) and self.kind is not str:
            if set(value) != {'low', 'high'}:
                raise SpecError(f'dimensions.{self.name} must be a list or {{low, high}}, '
                                f'got {value!r}')
            low, high = self.value(value['low']), self.value(value['high'])
            if low > high:
                raise SpecError(f'dimensions.{self.name}: low {low} > high {high}')
            if self.kind is int:
                return lambda generator: {field: int(generator.integers(low, high + 1))}
            return lambda generator: {field: float(generator.uniform(low, high))}
        values = self.values(value)
        return lambda generator: {field: values[int(generator.integers(0, len(values)))]}

    def arguments(self, run: RunParameters) -> list[str]:
        [field] = self.fields
        value = getattr(run, field)
        return [] if value is None else [self.flag, _flag_value(value)]


@dataclass(frozen=True)
class Slope(Scalar):
    """`slope` or `heading` (deg): the rover on a slope of `slope` deg whose downhill
    direction is `heading` deg around it, from its x axis (forward) towards its y axis
    (left): 0 the nose downhill, 90 the left side (Attitude.from_slope). Each is a number
    per run like any Scalar; the two become one `--tilt=ROLL,PITCH` (rad, bit for bit),
    written by the `slope` entry; a heading without a slope is the level deck."""

    def value(self, item: Any) -> Any:
        value = super().value(item)
        if self.name == 'slope' and not 0.0 <= value < 90.0:
            raise SpecError(f'dimensions.slope: {item!r} is not in [0, 90) deg')
        return value

    def arguments(self, run: RunParameters) -> list[str]:
        if self.name != 'slope' or run.slope is None:
            return []
        from kapvik_description.attitude import Attitude

        try:
            attitude = Attitude.from_slope(math.radians(run.slope),
                                           math.radians(run.heading or 0.0))
        except ValueError as error:
            raise SpecError(f'dimensions.slope: {error}') from None
        return [f'--tilt={attitude.roll!r},{attitude.pitch!r}']


def _flag_value(value: ParameterValue) -> str:
    return repr(value) if isinstance(value, float) else str(value)   # floats bit for bit


@dataclass(frozen=True)
class Mismatch:
    """Per-joint plant factors drawn within +-spread from a seed (sim --mismatch-seed):
    {spread, draws: N} in a grid (seeds 1..N), {spread} in combine: random (a seed a run)."""

    name: str = 'mismatch'
    fields: tuple[str, ...] = ('mismatch_spread', 'mismatch_seed')

    def grid(self, value: Any) -> list[Fields]:
        spread = self._spread(value)
        draws = value.get('draws')
        if set(value) != {'spread', 'draws'} or isinstance(draws, bool) \
                or not isinstance(draws, int) or draws < 1:
            raise SpecError(f'dimensions.mismatch needs draws >= 1 in a grid, got {value!r}')
        return [{'mismatch_spread': spread, 'mismatch_seed': draw}
                for draw in range(1, draws + 1)]

    def sampler(self, value: Any) -> Draw:
        spread = self._spread(value)
        if set(value) != {'spread'}:
            raise SpecError('dimensions.mismatch in combine: random takes only spread')
        return lambda generator: {'mismatch_spread': spread,
                                  'mismatch_seed': int(generator.integers(0, 2 ** 31))}

    def arguments(self, run: RunParameters) -> list[str]:
        if run.mismatch_seed is None:
            return []
        return ['--mismatch-seed', str(run.mismatch_seed),
                '--mismatch-spread', repr(run.mismatch_spread)]

    @staticmethod
    def _spread(value: Any) -> float:
        if not isinstance(value, Mapping) or 'spread' not in value:
            raise SpecError(f'dimensions.mismatch must be {{spread: X, draws: N}}, '
                            f'got {value!r}')
        spread = value['spread']
        if isinstance(spread, bool) or not isinstance(spread, (int, float)) \
                or not 0.0 <= spread < 1.0:
            raise SpecError(f'dimensions.mismatch.spread must be in [0, 1), got {spread!r}')
        return float(spread)


@dataclass(frozen=True)
class NodeParameters:
    """Any node parameters, a list of {node: {parameter: value}}: a params file per run
    (sim --params-file, written by the engine), no flag of its own."""

    name: str = 'node_parameters'
    fields: tuple[str, ...] = ('node_parameters',)

    def grid(self, value: Any) -> list[Fields]:
        return [{'node_parameters': entry} for entry in self._entries(value)]

    def sampler(self, value: Any) -> Draw:
        entries = self._entries(value)
        return lambda generator: {
            'node_parameters': entries[int(generator.integers(0, len(entries)))]}

    def arguments(self, run: RunParameters) -> list[str]:
        return []

    @staticmethod
    def _entries(value: Any) -> list[tuple[NodeParameter, ...]]:
        """Each {node: {parameter: value}} of the list as sorted (node, parameter, value)."""
        if not isinstance(value, list) or not value:
            raise SpecError(f'dimensions.node_parameters must be a non-empty list, '
                            f'got {value!r}')
        result = []
        for index, entry in enumerate(value):
            field = f'dimensions.node_parameters[{index}]'
            if not isinstance(entry, Mapping) or not all(
                    isinstance(node, str) and isinstance(values, Mapping) and values
                    for node, values in entry.items()):
                raise SpecError(f'{field} must map node names to {{parameter: value}}, '
                                f'got {entry!r}')
            triples: list[NodeParameter] = []
            for node, values in entry.items():
                for name, item in values.items():
                    if not isinstance(name, str) \
                            or not isinstance(item, (bool, int, float, str)):
                        raise SpecError(f'{field}.{node}.{name}: {item!r} is not a '
                                        f'parameter value (bool, number, string)')
                    triples.append((node, name, item))
            result.append(tuple(sorted(triples)))
        return result


# The dimensions, in the order of the sim flags and of the random draws (a new one goes
# last, so that the draws of the specs without it stay as they were).
DIMENSIONS: Mapping[str, Dimension] = {dimension.name: dimension for dimension in (
    Scalar('seed', int, '--seed'),                       # the encoder noise seed
    Scalar('mass_scale', float, '--mass-scale'),         # uniform plant scales
    Scalar('friction_scale', float, '--friction-scale'),
    Scalar('kp', float, '--kp'),                         # controller gains
    Scalar('kv', float, '--kv'),
    Scalar('encoder_noise_deg', float, '--encoder-noise-deg'),
    Scalar('sample_mass', float, '--sample-mass'),       # kg in the scoop
    Mismatch(),
    NodeParameters(),
    Slope('slope', float, '--tilt'),                     # deg of tilt, its downhill heading
    Slope('heading', float, '--tilt'),
    Scalar('timing', str, '--timing', choices=('lspb', 'time_optimal')),   # the planner's
    Scalar('margin', float, '--margin', field='torque_margin'),   # time_optimal's reserve
)}
# The dimensions a grid's `cases` may set together, one value each.
SCALAR_DIMENSIONS: Mapping[str, Scalar] = {
    name: dimension for name, dimension in DIMENSIONS.items() if isinstance(dimension, Scalar)}
