//! Geometry helpers shared by several pipelines (polygons, rasterisation, transforms).
