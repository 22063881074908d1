"""Ground and terrain model: the DTM equals scipy's griddata (linear inside the hull,
nearest outside), and the morphological filter finds the ground under trees."""
from __future__ import annotations

import numpy as np
from scipy.interpolate import griddata

from planner.maps.lidar.ground import GroundParams, ground_points, terrain_model
from planner.maps.lidar.pointcloud import PointCloud
from planner.maps.lidar.raster import Raster


def grid(rows=40, cols=50, cell=0.5, x0=1000.0, y0=2000.0):
    return Raster(np.zeros((rows, cols)), (x0, cell, 0.0, y0, 0.0, -cell))


def test_dtm_matches_griddata_linear_with_nearest_outside_the_hull():
    rng = np.random.default_rng(3)
    g = grid()
    # ground points over the middle of the grid only, so part of it is outside the hull;
    # a jittered 1 m lattice puts each in its own 0.5 m cell (the DTM keeps one per cell)
    lattice = np.stack(np.meshgrid(np.arange(1003.0, 1022.0), np.arange(1983.0, 1998.0)), -1).reshape(-1, 2)
    xy = lattice + rng.uniform(-0.2, 0.2, lattice.shape)
    z = 50 + 0.3 * xy[:, 0] - 0.2 * xy[:, 1] + rng.normal(0, 0.3, len(xy))
    dtm = terrain_model(np.column_stack([xy, z]), g).values
    cc, rr = np.meshgrid(np.arange(50) + 0.5, np.arange(40) + 0.5)
    centres = g.to_crs(cc.ravel(), rr.ravel())
    linear = griddata(xy, z, centres, method="linear").reshape(g.shape)
    nearest = griddata(xy, z, centres, method="nearest").reshape(g.shape)
    inside = ~np.isnan(linear)
    assert 0.2 < inside.mean() < 0.9
    assert np.allclose(dtm[inside], linear[inside], atol=1e-9)
    assert np.allclose(dtm[~inside], nearest[~inside])


def test_morphological_filter_finds_sloped_ground_under_trees():
    rng = np.random.default_rng(4)
    n = 30_000
    x, y = rng.uniform(0, 60, n), rng.uniform(0, 60, n)
    ground = 0.15 * x + 0.05 * y
    trees = np.zeros(n)
    for tx, ty, h, r in [(15, 15, 20, 4), (40, 20, 15, 5), (30, 45, 25, 6)]:
        d = np.hypot(x - tx, y - ty) / r
        trees = np.maximum(trees, np.where(d < 1, h * np.sqrt(np.clip(1 - d**2, 0, 1)), 0))
    hit_ground = rng.random(n) < 0.1
    z = ground + np.where(hit_ground, 0.0, trees)
    cloud = PointCloud(np.column_stack([x, y, z]), np.ones(n, np.uint8), None)
    found, how = ground_points(cloud, GroundParams())
    assert how == "estimated"
    truth = 0.15 * found[:, 0] + 0.05 * found[:, 1]
    assert np.abs(found[:, 2] - truth).max() < 0.5  # no canopy point taken for ground
    assert len(found) > 1000                         # and most open cells kept
