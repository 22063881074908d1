"""Overlapping crowns are merged or separated so that the polyhedra are always disjoint,
a gap apart, and inside the area (planner/maps/lidar/overlap.py)."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st
from shapely.geometry import Polygon, box

from planner.maps.lidar.overlap import clip_boxes, separate_boxes, separate_outlines

EXTENT = (0.0, 0.0, 100.0, 80.0)
GAP = 1.0

boxes_strategy = st.lists(
    st.tuples(st.floats(-5, 95), st.floats(-5, 75), st.floats(0.5, 25), st.floats(0.5, 25),
              st.floats(2, 40)),
    min_size=0, max_size=40)


def assert_layout(polygons, gap=GAP, area=box(*EXTENT)):
    frame = area.buffer(-gap * 0.999)
    for k, a in enumerate(polygons):
        assert a.is_valid and a.area > 0
        assert frame.contains(a), k
        for b in polygons[k + 1:]:
            assert a.distance(b) >= gap * 0.999


@settings(max_examples=60, deadline=None)
@given(boxes_strategy)
def test_separated_boxes_are_disjoint_boxes_inside_the_area(raw):
    boxes = np.array([[x, y, x + w, y + h] for x, y, w, h, _ in raw]).reshape(-1, 4)
    heights = np.array([t[4] for t in raw])
    out, out_heights = separate_boxes(boxes, heights, extent=EXTENT, gap=GAP)
    assert len(out) == len(out_heights) <= len(boxes)
    assert_layout([box(*b) for b in out])
    if len(out):  # merging keeps the tallest height; nothing grows taller
        assert out_heights.max() <= heights.max()


def test_mostly_overlapping_boxes_merge_and_slightly_overlapping_ones_are_cut():
    boxes = np.array([[10, 10, 20, 20], [11, 11, 21, 21],   # 81 % overlap: merged
                      [40, 10, 50, 20], [49, 12, 60, 18]])  # 1 m deep overlap: cut
    out, heights = separate_boxes(boxes, np.array([5.0, 9.0, 7.0, 3.0]), extent=EXTENT, gap=GAP)
    assert len(out) == 3
    merged = out[np.argmax(heights)]
    assert np.allclose(merged, [10, 10, 21, 21]) and heights.max() == 9.0
    left, right = sorted(out[heights < 9.0].tolist())
    assert left[2] + GAP == right[0] == 50.0  # cut at the overlap's middle, 49.5 +- gap/2
    assert left[1] == 10 and right[1] == 12  # the other axis untouched


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(5, 95), st.floats(5, 75), st.floats(1, 12), st.integers(3, 9),
                          st.floats(2, 40)), max_size=20))
def test_separated_outlines_are_disjoint_and_inside(raw):
    outlines = []
    for cx, cy, r, n, _ in raw:
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
        radii = r * (0.6 + 0.4 * np.cos(3 * angles) ** 2)  # star-ish, often non-convex
        outlines.append(np.column_stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)]))
    heights = np.array([t[4] for t in raw])
    out, out_heights = separate_outlines(outlines, heights, area=box(*EXTENT), gap=GAP, min_area=0.5)
    polygons = [Polygon(o) for o in out]
    assert_layout(polygons)
    assert all(p.exterior.is_ccw for p in polygons)
    if len(raw):
        assert len(out) >= 1 and out_heights.max() == heights.max()  # the tallest crown is kept


@settings(max_examples=40, deadline=None)
@given(boxes_strategy)
def test_boxes_against_a_polygon_area_stay_inside_it(raw):
    triangle = Polygon([(0, 0), (100, 0), (0, 80)])
    boxes = np.array([[x, y, x + w, y + h] for x, y, w, h, _ in raw]).reshape(-1, 4)
    heights = np.array([t[4] for t in raw])
    disjoint, heights = separate_boxes(boxes, heights, extent=triangle.bounds, gap=GAP)
    out, out_heights = clip_boxes(disjoint, heights, area=triangle, gap=GAP, min_area=0.5)
    assert len(out) == len(out_heights) <= len(disjoint)
    polygons = [Polygon(o) for o in out]
    assert_layout(polygons, area=triangle)
    for o, p in zip(out, polygons):  # boxes well inside the triangle are still boxes
        if triangle.buffer(-GAP).contains(p.envelope):
            assert len(o) == 4
