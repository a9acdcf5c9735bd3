"""The map of ground sites the scoop can reach: the grid, the reasons, and each reachable
site's sortie time and energy as the sum over its planned legs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kapvik_description import RobotDescription
from kapvik_planner.workspace import (
    CSV_COLUMNS,
    SortiePredictor,
    csv_rows,
    grid_extent,
    grid_sites,
    ground_reach,
    workspace_map,
)

COARSE = 0.2   # m


@pytest.fixture(scope='module')
def predictor(robot: RobotDescription) -> SortiePredictor:
    return SortiePredictor(robot)


@pytest.fixture(scope='module')
def coarse_map(robot: RobotDescription, predictor: SortiePredictor) -> list:
    return workspace_map(robot, COARSE, predictor=predictor)


def test_the_grid_covers_the_reach_on_multiples_of_the_spacing(robot: RobotDescription) -> None:
    sites = np.array(grid_sites(robot, COARSE))
    x_min, x_max, y_min, y_max = grid_extent(robot)
    assert np.all((sites[:, 0] >= x_min) & (sites[:, 0] <= x_max))
    assert np.all((sites[:, 1] >= y_min) & (sites[:, 1] <= y_max))
    np.testing.assert_allclose(sites / COARSE, np.round(sites / COARSE), atol=1e-9)
    assert len(sites) == len(np.unique(np.round(sites / COARSE), axis=0))
    assert x_max - x_min == pytest.approx(2.0 * ground_reach(robot))
    with pytest.raises(ValueError, match='spacing'):
        grid_sites(robot, 0.0)


def test_the_described_site_sums_its_planned_legs(robot: RobotDescription,
                                                  predictor: SortiePredictor) -> None:
    record = predictor.site_record(0.6, 0.0)
    assert record.reachable and record.reason == ''
    site = predictor.resolver.site_goal(0.6, 0.0)
    legs = predictor.legs(site)
    assert [leg.goal for leg in legs] == ['sample_retrieval', 'scoop', 'sample_retrieval',
                                          'sample_transfer', 'dump', 'sample_transfer',
                                          'stowage']
    assert [leg.payload for leg in legs] == [False, False, True, True, True, False, False]
    plans = [predictor.plan_leg(leg, site) for leg in legs]
    assert record.time_s == pytest.approx(math.fsum(plan.duration for plan in plans))
    energies = [predictor.positive_work(plan, leg.payload)
                for plan, leg in zip(plans, legs, strict=True)]
    assert record.energy_j == pytest.approx(math.fsum(energies))
    assert all(energy > 0.0 for energy in energies)
    # the report's scenario stays the route of its leg
    assert plans[0].kind == 'described' and plans[3].kind == 'described'


@pytest.mark.parametrize('x, y, text', [
    (0.0, 0.0, 'on the rover'),
    (0.9, 0.5, "beyond the arm's reach"),
    (0.3, 0.0, 'no retrieval pose at the sample_retrieval pitch'),
])
def test_unreachable_sites_carry_the_reason(predictor: SortiePredictor, x: float, y: float,
                                            text: str) -> None:
    record = predictor.site_record(x, y)
    assert not record.reachable and text in record.reason
    assert math.isnan(record.time_s) and math.isnan(record.energy_j)


def test_a_coarse_map(robot: RobotDescription, coarse_map: list) -> None:
    assert [(record.x, record.y) for record in coarse_map] == grid_sites(robot, COARSE)
    reachable = [record for record in coarse_map if record.reachable]
    assert len(reachable) >= 3
    for record in coarse_map:
        if record.reachable:
            assert record.reason == '' and record.time_s > 0.0 and record.energy_j > 0.0
        else:
            assert record.reason
    # several sites, several sorties: the reachable ones are not one site's copies
    assert len({record.time_s for record in reachable}) > 1


def test_csv_rows(coarse_map: list) -> None:
    rows = list(csv_rows(coarse_map))
    assert rows[0] == list(CSV_COLUMNS)
    assert len(rows) == len(coarse_map) + 1
    for row, record in zip(rows[1:], coarse_map, strict=True):
        assert row[2] == ('true' if record.reachable else 'false')
        assert (row[4] == '') == (not record.reachable)
        if record.reachable:
            assert float(row[4]) == pytest.approx(record.time_s, rel=1e-5)
