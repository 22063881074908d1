"""LiDAR point clouds and canopy height models -> geometric proxies (Sec. 4.1.1).

The pipeline, one module per step: pointcloud (read LAS/LAZ) -> ground (class 2/9
ground or a progressive morphological filter; DTM by Delaunay interpolation) -> chm
(CHM = DSM - DTM; or a GeoTIFF / numpy CHM through raster) -> segmentation (blur,
morphological step, adaptive Gaussian threshold, contours, boxes or RDP outlines, max
heights) -> overlap (merge or separate so that polyhedra are disjoint) -> to_proxy
(pixel -> CRS -> WGS84 -> local ENU, ProxyMap). build runs it end to end and
validates; figure draws Fig. 4.2 (d), (f). `flighttest proxy` parses its command line in
the console-script layer (flighttest/cli/proxy.py).

May import geometry and planner's top-level leaves. Nothing heavy is imported here, so
that the console script starts fast.
"""
