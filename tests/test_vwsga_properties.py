"""Properties of VWSGA and VWSGA+ over random Monte Carlo (Sec. 4.2) and Voronoi
(Appendix A) maps and the constraint grid of Table 4.1."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.constraints import Constraints
from planner.construction.colouring import is_proper
from planner.coverage.coverage import plan_coverage
from planner.geometry.proxy import ProxyError
from planner.maps.generators import monte_carlo_map, voronoi_map
from planner.viewpoints.vantage import has_vantage_vertex
from planner.viewpoints.vwsga import plan_vwsga, vwsga_stages

maps = st.builds(lambda make, seed: make(seed), st.sampled_from([monte_carlo_map, voronoi_map]),
                 st.integers(0, 10_000))
constraints = st.builds(lambda a, dz, z_min: Constraints(a, z_min, z_min + dz),
                        st.sampled_from([40.0, 60.0]), st.sampled_from([5.0, 10.0, 15.0, 20.0, 25.0, 30.0]),
                        st.sampled_from([25.0, 30.0, 40.0]))


@settings(max_examples=25, deadline=None)
@given(proxy=maps, c=constraints)
def test_vwsga_colouring_is_proper_and_covers_everything(proxy, c):
    s = vwsga_stages(proxy, c, variant="vwsga")
    assert s.colouring.algorithm == "kooshesh-moret"  # every copy on the cut polygon's perimeter
    assert s.colouring.proper and is_proper(s.colouring.copies, s.colouring.colour)
    assert s.selection.method == "three-colouring"
    assert has_vantage_vertex(s.triangulation.triangles, s.selection.vertices)
    plan = plan_vwsga(proxy, c, variant="vwsga")
    assert plan_coverage(proxy, plan, c.alpha_deg).percent == 100.0
    with_tops = plan_vwsga(proxy, c, variant="vwsga", top_faces=True)
    assert plan_coverage(proxy, with_tops, c.alpha_deg, include_top_faces=True).percent == 100.0


@settings(max_examples=25, deadline=None)
@given(proxy=maps, c=constraints)
def test_vwsga_plus_stays_in_the_box_and_covers_everything(proxy, c):
    """...or refuses a map whose top faces are inset from their bottoms by d_hat or more
    (no vantage vertex under z_max could see such a side face, Eq. 3.1)."""
    d_hat = c.d_hat(proxy.z_top)
    inset = max((np.linalg.norm(p.top[:, :2] - p.bottom[:, :2], axis=1).max() for p in proxy.polyhedra), default=0)
    if inset >= d_hat:
        with pytest.raises(ProxyError, match="inset"):
            vwsga_stages(proxy, c, variant="vwsga+")
        return
    s = vwsga_stages(proxy, c, variant="vwsga+")
    assert has_vantage_vertex(s.triangulation.triangles, s.selection.vertices)
    if s.colouring.proper:
        assert s.selection.method == "three-colouring"
    plan = plan_vwsga(proxy, c, variant="vwsga+")
    z = plan.points[:, 2]
    assert np.all(z >= c.z_min) and np.all(z <= c.z_max)
    report = plan_coverage(proxy, plan, c.alpha_deg)
    assert report.percent == 100.0, report.missed_faces(plan.coverage_proxy)
