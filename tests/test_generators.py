"""Map generators (Sec. 4.2 Monte Carlo, Appendix A Voronoi): seeded, in range, valid."""
import numpy as np
import pytest
from shapely.geometry import Polygon

from planner.geometry.validation import validate_map
from planner.maps.generators import monte_carlo_map, voronoi_map


def polygons(proxy):
    return [Polygon(p.bottom[:, :2]) for p in proxy.polyhedra]


@pytest.mark.parametrize("make,n_range,sides", [(monte_carlo_map, (4, 10), (3, 6)), (voronoi_map, (1, 15), (3, 5))])
@pytest.mark.parametrize("seed", range(8))
def test_maps_are_valid(make, n_range, sides, seed):
    proxy = make(seed)
    area = Polygon(proxy.boundary)
    assert area.area == pytest.approx(1600.0)
    assert n_range[0] <= len(proxy.polyhedra) <= n_range[1]
    polys = polygons(proxy)
    for p, shape in zip(proxy.polyhedra, polys):
        assert sides[0] <= p.n <= sides[1]
        assert np.all(p.bottom[:, 2] == 0) and 10 <= p.top[0, 2] <= 25
        assert shape.is_valid and shape.exterior.is_ccw
        assert area.contains(shape)
        assert shape.buffer(1e-9).contains(Polygon(p.top[:, :2]))
    for i, a in enumerate(polys):
        for b in polys[i + 1:]:
            assert not a.intersects(b)


def test_same_seed_same_map_different_seed_different_map():
    a, b, c = monte_carlo_map(5), monte_carlo_map(5), monte_carlo_map(6)
    assert all(np.array_equal(p.bottom, q.bottom) for p, q in zip(a.polyhedra, b.polyhedra))
    assert len(a.polyhedra) != len(c.polyhedra) or not np.allclose(a.polyhedra[0].bottom, c.polyhedra[0].bottom)
    assert np.array_equal(voronoi_map(2).polyhedra[0].top, voronoi_map(2).polyhedra[0].top)


def test_maps_pass_the_planner_validation():
    for seed in range(40):
        validate_map(monte_carlo_map(seed))
        validate_map(voronoi_map(seed))
