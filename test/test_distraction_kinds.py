"""One list of distraction kinds, and the physics refuses a kind it does not know."""

import dataclasses

import pytest

from raed_ros.aurora import ground_truth
from raed_ros.cell import CellConfig, distraction, draw_distraction
from raed_ros.cell.physics import World


def test_stored_codes_are_the_cells_kinds_after_none():
    assert ground_truth.DISTRACTION_KINDS == ('none',) + distraction.KINDS
    for scenario, seed in (('object_arrangement', 1), ('air_hockey', 2)):
        drawn = draw_distraction(scenario, 1.0, seed, 0)
        row = ground_truth.distraction_row(drawn)
        assert ground_truth.DISTRACTION_KINDS[int(row[0])] == drawn.kind
    assert ground_truth.distraction_row(None)[0] == 0


@pytest.mark.parametrize('scenario', ['object_arrangement', 'air_hockey'])
def test_every_kind_is_applied_and_an_unknown_kind_is_an_error(scenario):
    config = CellConfig()
    drawn = draw_distraction(scenario, 1.0, 3, 5)
    with World(scenario, config, drawn) as world:
        objects = len(world.objects)
    with World(scenario, config, None) as world:
        assert objects == len(world.objects) + (drawn.kind == 'puck')
    unknown = dataclasses.replace(drawn, kind='wind')
    with pytest.raises(ValueError, match="distraction.kind.*'wind'"):
        World(scenario, config, unknown)
