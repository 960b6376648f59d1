//! Geometry helpers shared by several pipelines (polygons, rasterisation, transforms).
//!
//! Polygons are slices of `[x, y]` points in pixel coordinates with pixel
//! centres at integers (the convention of [`crate::imgproc::Plane::sample`]):
//! pixel `(i, j)` covers `[i-0.5, i+0.5) × [j-0.5, j+0.5)`. Binary images are
//! [`BinaryMask`]s ([`PackedMask`]s when bit-packed). Used by the traffic pipeline (thesis §2.3.1.3: mask
//! polygons, rasterisation, contour simplification) and its proposal stage.

mod components;
mod contour;
mod mask;
mod morphology;
mod packed;
mod polygon;
mod raster;
mod simplify;

pub use components::{connected_components, Component};
pub use contour::trace_outer_contour;
pub use mask::BinaryMask;
pub use morphology::{close, dilate, erode, open};
pub use packed::PackedMask;
pub use polygon::{
    centroid, convex_hull, orient_ccw, perimeter, point_at_arclength, point_in_polygon,
    polygon_area, polygon_bounds, segments_intersect, self_intersects, signed_area,
    vertex_arclengths,
};
pub use raster::{rasterize_coverage, rasterize_coverage_region};
pub use simplify::douglas_peucker;

/// A 2-D point `[x, y]`.
pub type Point = [f64; 2];
