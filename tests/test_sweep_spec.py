"""The sweep spec (pure): expansion into runs, the dimension table, the run keys."""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import math
import pathlib
from typing import Any

import numpy as np
import pytest

from kapvik_bringup.sweeps.dimensions import DIMENSIONS, RunParameters, Scalar, SpecError
from kapvik_bringup.sweeps.spec import load_spec, parse_spec

SCENARIOS = ('stowage_to_navigation', 'stowage_to_sample_retrieval')
REPORT_SCENARIOS = ('stowage_to_navigation', 'stowage_to_sample_retrieval',
                    'sample_retrieval_to_sample_transfer')
SHORT = 'stowage_to_nudge'
CAMPAIGNS = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'sweeps'


def test_grid_expands_every_combination_per_scenario() -> None:
    spec = parse_spec({'name': 'grid', 'scenarios': list(SCENARIOS), 'dimensions': {
        'seed': [1, 2], 'kp': [90.0, 110.0],
        'cases': [{'mass_scale': 1.1, 'friction_scale': 0.9}, {'mass_scale': 0.9}],
        'mismatch': {'spread': 0.05, 'draws': 3}}}, SCENARIOS)
    assert len(spec.runs) == 2 * 2 * 2 * 2 * 3
    assert len(set(spec.runs)) == len(spec.runs)
    assert spec.runs[0] == RunParameters(scenario=SCENARIOS[0], seed=1, kp=90.0,
                                         mass_scale=1.1, friction_scale=0.9,
                                         mismatch_spread=0.05, mismatch_seed=1)
    assert {run.mismatch_seed for run in spec.runs} == {1, 2, 3}
    assert {run.friction_scale for run in spec.runs if run.mass_scale == 0.9} == {1.0}
    assert [run.scenario for run in spec.runs].count(SCENARIOS[1]) == 24


def test_grid_order_is_the_order_written_with_the_scenario_innermost() -> None:
    spec = parse_spec({'scenarios': list(SCENARIOS), 'dimensions': {
        'seed': [1, 2],
        'node_parameters': [{'controller_node': {'acceleration_noise': 1e-3}},
                            {'controller_node': {'acceleration_noise': 2e-3,
                                                 'disturbance_drift': 6e-4}}]}}, SCENARIOS)
    assert [(run.seed, run.node_parameters[0][2], run.scenario) for run in spec.runs] == [
        (seed, noise, scenario) for seed in (1, 2) for noise in (1e-3, 2e-3)
        for scenario in SCENARIOS]
    assert spec.runs[-1].params_file() == {'controller_node': {'ros__parameters': {
        'acceleration_noise': 2e-3, 'disturbance_drift': 6e-4}}}
    assert spec.runs[0].key() != spec.runs[2].key()
    with pytest.raises(SpecError, match='node_parameters'):
        parse_spec({'dimensions': {'node_parameters': [{'controller_node': 3}]}}, SCENARIOS)


def test_random_draws_are_reproducible_and_within_their_ranges() -> None:
    document = {'scenarios': 'all', 'combine': 'random', 'runs': 50, 'draw_seed': 4,
                'dimensions': {'seed': {'low': 1, 'high': 5}, 'kv': [18.0, 22.0],
                               'friction_scale': {'low': 0.9, 'high': 1.1},
                               'mismatch': {'spread': 0.1}}}
    spec = parse_spec(document, SCENARIOS)
    assert spec.runs == parse_spec(document, SCENARIOS).runs
    assert spec.runs != parse_spec(document | {'draw_seed': 5}, SCENARIOS).runs
    assert len(spec.runs) == 100 and spec.scenarios == SCENARIOS
    assert {run.seed for run in spec.runs} == {1, 2, 3, 4, 5}
    assert {run.kv for run in spec.runs} == {18.0, 22.0}
    assert all(0.9 <= run.friction_scale <= 1.1 for run in spec.runs)
    assert len({run.mismatch_seed for run in spec.runs}) == 100
    assert {run.mismatch_spread for run in spec.runs} == {0.1}
    assert {run.mass_scale for run in spec.runs} == {1.0}   # not swept: the default


@pytest.mark.parametrize('document, problem', [
    ({'scenarios': ['nowhere']}, 'unknown scenarios'),
    ({'dimensions': {'payload_mass': [1.0]}}, 'dimensions must map'),
    ({'dimensions': {'seed': [1.5]}}, 'not an integer'),
    ({'dimensions': {'kp': []}}, 'non-empty list'),
    ({'dimensions': {'mismatch': {'spread': 0.1}}}, 'draws'),
    ({'dimensions': {'mismatch': {'spread': 1.5, 'draws': 2}}}, 'spread'),
    ({'dimensions': {'seed': [1], 'cases': [{'seed': 2}]}}, 'both a dimension and in cases'),
    ({'combine': 'random'}, 'runs'),
    ({'combine': 'random', 'runs': 2, 'dimensions': {'cases': [{'kp': 1.0}]}}, 'grid'),
    ({'combine': 'random', 'runs': 2, 'dimensions': {'kp': {'low': 2.0, 'high': 1.0}}},
     'low'),
    ({'runs': 3}, 'combine: random'),
    ({'combine': 'sobol'}, 'combine'),
    ({'unknown': 1}, 'unknown keys'),
])
def test_bad_specs_are_refused_naming_the_field(document: dict, problem: str) -> None:
    with pytest.raises(SpecError, match=problem):
        parse_spec(document, SCENARIOS)


def test_run_key_and_sim_arguments() -> None:
    run = RunParameters(scenario=SHORT, seed=3, kp=90.0, mismatch_spread=0.1, mismatch_seed=7)
    assert run.key('a') == RunParameters(**run.as_dict()).key('a')
    assert run.key('a') != run.key('b')   # another description
    assert run.key('a') != RunParameters(**run.as_dict() | {'seed': 4}).key('a')
    assert run.sim_arguments() == ['--seed', '3', '--mass-scale', '1.0', '--friction-scale',
                                   '1.0', '--kp', '90.0', '--mismatch-seed', '7',
                                   '--mismatch-spread', '0.1']
    loaded = RunParameters(scenario=SHORT, sample_mass=0.2)
    assert loaded.sim_arguments()[-2:] == ['--sample-mass', '0.2']
    assert loaded.key('a') != RunParameters(scenario=SHORT).key('a')


def test_the_committed_campaign_specs_expand() -> None:
    robustness = load_spec(CAMPAIGNS / 'robustness.yaml', REPORT_SCENARIOS)
    assert len(robustness.runs) == 3 * 100
    assert all(run.mismatch_spread == 0.1 for run in robustness.runs)
    tuning = load_spec(CAMPAIGNS / 'tuning.yaml', REPORT_SCENARIOS)
    assert len(tuning.runs) == 5 * 120
    assert {run.seed for run in tuning.runs[:5 * 5 * 3]} == {1}   # the seeds outermost


# Specs over every dimension, a grid and random draws, beside the committed campaigns.
EVERY_DIMENSION_GRID = {'scenarios': ['stowage_to_navigation'], 'dimensions': {
    'kp': [90.0, 110.0], 'seed': [1, 2], 'encoder_noise_deg': [0.02],
    'sample_mass': [0.07, 0.14], 'mismatch': {'spread': 0.05, 'draws': 2},
    'cases': [{'mass_scale': 1.1, 'friction_scale': 0.9}, {'kv': 18.0}],
    'node_parameters': [{'controller_node': {'acceleration_noise': 2.0e-3}}]}}
EVERY_DIMENSION_RANDOM = {'scenarios': 'all', 'combine': 'random', 'runs': 7, 'draw_seed': 3,
                          'dimensions': {
    'node_parameters': [{'controller_node': {'acceleration_noise': 2.0e-3}},
                        {'controller_node': {'acceleration_noise': 1.0e-3}}],
    'mismatch': {'spread': 0.05}, 'sample_mass': {'low': 0.05, 'high': 0.2},
    'encoder_noise_deg': [0.02, 0.03], 'kv': {'low': 15.0, 'high': 25.0},
    'kp': [90.0, 100.0, 110.0], 'friction_scale': {'low': 0.9, 'high': 1.1},
    'mass_scale': {'low': 0.9, 'high': 1.1}, 'seed': {'low': 1, 'high': 1000}}}


@pytest.mark.parametrize('source, count, first, digest', [
    ('robustness.yaml', 300, 'f169d95d942f639d', '17caa665c3e2752c'),
    ('tuning.yaml', 600, '1861418c6a96cf0c', '860137c97ed9e51c'),
    (EVERY_DIMENSION_GRID, 32, '4601be7a3a89674a', '43183c21e3863f83'),
    (EVERY_DIMENSION_RANDOM, 21, '6526cf8b13489f89', '5943486b1fcdae1f'),
])
def test_run_keys_are_those_the_stored_results_were_written_with(
        source: str | dict[str, Any], count: int, first: str, digest: str) -> None:
    """Stored results are matched by run key: the same spec must give the same runs, drawn
    in the same order, with the same keys (values recorded from the sweeps of
    docs/control.md's campaigns)."""
    spec = load_spec(CAMPAIGNS / source, REPORT_SCENARIOS) if isinstance(source, str) \
        else parse_spec(source, REPORT_SCENARIOS)
    keys = [run.key('a description') for run in spec.runs]
    assert (len(keys), keys[0]) == (count, first)
    assert hashlib.sha256(' '.join(keys).encode()).hexdigest()[:16] == digest
    assert RunParameters('stowage_to_navigation').key() == '8315b05a7562dec4'


def test_a_field_added_to_the_runs_keys_only_the_runs_that_set_it() -> None:
    @dataclass(frozen=True)
    class WithTilt(RunParameters):
        roll: float | None = None

    plain = RunParameters(SHORT, seed=3, kp=90.0)
    assert WithTilt(SHORT, seed=3, kp=90.0).key('a') == plain.key('a')
    assert WithTilt(SHORT, seed=3, kp=90.0, roll=0.1).key('a') != plain.key('a')


def test_every_run_field_is_one_dimensions_and_every_flag_is_passed() -> None:
    owners = [field for dimension in DIMENSIONS.values() for field in dimension.fields]
    assert sorted(owners) == sorted(set(RunParameters.__dataclass_fields__) - {'scenario'})
    run = RunParameters(SHORT, seed=5, mass_scale=1.1, friction_scale=0.9, kp=80.0, kv=18.0,
                        encoder_noise_deg=0.02, sample_mass=0.1, mismatch_spread=0.05,
                        mismatch_seed=9,
                        node_parameters=(('controller_node', 'acceleration_noise', 2e-3),))
    flags = [argument for argument in run.sim_arguments() if argument.startswith('--')]
    assert flags == ['--seed', '--mass-scale', '--friction-scale', '--kp', '--kv',
                     '--encoder-noise-deg', '--sample-mass', '--mismatch-seed',
                     '--mismatch-spread']
    assert RunParameters(SHORT).sim_arguments() == ['--seed', '1', '--mass-scale', '1.0',
                                                    '--friction-scale', '1.0']


def test_a_choice_dimension_checks_its_values_and_draws_among_them() -> None:
    timing = Scalar('timing', str, '--timing', choices=('lspb', 'time_optimal'))
    assert timing.grid(['lspb', 'time_optimal']) == [{'timing': 'lspb'},
                                                      {'timing': 'time_optimal'}]
    draw = timing.sampler(['lspb', 'time_optimal'])
    generator = np.random.default_rng(0)
    assert {draw(generator)['timing'] for _ in range(20)} == {'lspb', 'time_optimal'}
    with pytest.raises(SpecError, match=r"dimensions.timing: 'trapezoid' is not one of"):
        timing.grid(['trapezoid'])
    with pytest.raises(SpecError, match='dimensions.timing must be a non-empty list'):
        timing.sampler({'low': 'lspb', 'high': 'time_optimal'})
    margin = Scalar('margin', float, '--torque-margin', field='torque_margin')
    assert margin.grid([1, 0.9]) == [{'torque_margin': 1.0}, {'torque_margin': 0.9}]


def test_missions_are_named_like_scenarios_and_all_is_the_scenarios() -> None:
    spec = parse_spec({'scenarios': [SCENARIOS[0], 'sample_return'],
                       'dimensions': {'seed': [1, 2]}}, SCENARIOS,
                      mission_names=('sample_return',))
    assert [run.scenario for run in spec.runs] == [SCENARIOS[0], 'sample_return'] * 2
    assert parse_spec({'scenarios': 'all'}, SCENARIOS, mission_names=('sample_return',)
                      ).scenarios == SCENARIOS
    with pytest.raises(SpecError, match=r"unknown scenarios \['sample_return'\]"):
        parse_spec({'scenarios': ['sample_return']}, SCENARIOS)


def test_load_spec_takes_the_names_from_the_description(tmp_path: pathlib.Path) -> None:
    path = tmp_path / 'mission.yaml'
    path.write_text('scenarios: [sample_return, stowage_to_navigation]\n')
    spec = load_spec(path)
    assert spec.scenarios == ('sample_return', 'stowage_to_navigation')
    assert spec.description is None


def test_slope_and_heading_become_one_tilt_and_timing_its_flags() -> None:
    from kapvik_bringup.cli_support import parse_tilt
    from kapvik_description import Attitude

    spec = parse_spec({'scenarios': [SCENARIOS[0]], 'dimensions': {
        'slope': [0.0, 20.0], 'heading': [0.0, 135.0], 'timing': ['time_optimal'],
        'margin': [0.2]}}, SCENARIOS)
    assert len(spec.runs) == 4
    for run in spec.runs:
        arguments = run.sim_arguments()
        assert arguments[-4:] == ['--timing', 'time_optimal', '--margin', '0.2']
        [tilt] = [argument for argument in arguments if argument.startswith('--tilt=')]
        attitude = parse_tilt(tilt.removeprefix('--tilt='))
        expected = Attitude.from_slope(math.radians(run.slope), math.radians(run.heading))
        assert (attitude.roll, attitude.pitch) == (expected.roll, expected.pitch)   # bit for bit
    # a heading alone is the level deck: no flag; the new fields leave old keys alone
    assert RunParameters(SHORT, heading=90.0).sim_arguments() == RunParameters(
        SHORT).sim_arguments()
    assert RunParameters(SHORT).key() == RunParameters(SHORT, slope=None).key()
    with pytest.raises(SpecError, match=r'dimensions.slope: -5.0 is not in \[0, 90\) deg'):
        parse_spec({'scenarios': [SCENARIOS[0]], 'dimensions': {'slope': [-5.0]}}, SCENARIOS)
    with pytest.raises(SpecError, match="dimensions.timing: 'fast' is not one of"):
        parse_spec({'scenarios': [SCENARIOS[0]], 'dimensions': {'timing': ['fast']}}, SCENARIOS)
