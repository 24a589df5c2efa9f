"""The speed benchmark's fixtures: the box corridors and the numpy all-pairs reference."""

import math

import numpy as np
import pytest

from benchmarks.speed import box_corridor, median_us, numpy_all_pairs
from corridor_env.world import World


@pytest.mark.parametrize("m", [20, 500])
def test_box_corridor_has_the_requested_segment_count(m):
    assert World(box_corridor(m)).segments.shape == (m, 4)


def test_box_corridor_rejects_bad_counts():
    with pytest.raises(ValueError, match="multiple of 4"):
        box_corridor(22)


def test_numpy_reference_equals_the_grid_cast():
    world = World(box_corridor(500))
    angles = np.linspace(-math.pi, math.pi, 361)
    ours, _ = world.cast(10.0, 0.2, angles, 50.0)
    ref = numpy_all_pairs(world.segments, 10.0, 0.2, angles, 50.0)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)


def test_median_us_reports_median_and_p99():
    med, p99 = median_us(lambda: sum(range(100)), 50)
    assert 0 < med <= p99
