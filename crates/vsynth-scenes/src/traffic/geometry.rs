//! The traffic scene's geometry: the pinhole projection of the road (thesis
//! §2.3, eq. 2.1), vehicle boxes, their silhouettes, faces and soft shadows,
//! the window that holds a vehicle and its shadow, and the pixel-box helpers
//! rendering uses.

use vsynth_core::geometry::{convex_hull, polygon_bounds, Point};

use super::config::PlacedVehicle;
use super::render::TrafficScene;

impl TrafficScene {
    pub(super) fn horizon_px(&self) -> f64 {
        self.config.horizon * self.config.height as f64
    }

    pub(super) fn cx(&self) -> f64 {
        self.config.width as f64 / 2.0
    }

    /// Lateral position (metres from the left road edge) of a lane centre.
    pub fn lane_u(&self, lane: usize) -> f64 {
        (lane as f64 + 0.5) * self.config.lane_width_m
    }

    /// Project a road point (lateral `u`, height `h`, distance `z`) to the image.
    pub fn project(&self, u: f64, h: f64, z: f64) -> Point {
        let c = &self.config;
        let z = z.max(1e-3);
        [
            self.cx() + c.focal_px * (u - c.camera_lateral_m) / z,
            self.horizon_px() + c.focal_px * (c.camera_height_m - h) / z,
        ]
    }

    /// Distance at which the road point is seen at image row `y` (inverse of the ground projection).
    pub fn ground_z_at_row(&self, y: f64) -> f64 {
        let c = &self.config;
        c.focal_px * c.camera_height_m / (y - self.horizon_px()).max(1e-6)
    }

    fn box_corners(&self, v: &PlacedVehicle) -> [[f64; 3]; 8] {
        let u = self.lane_u(v.lane);
        let (l, w, h) = (v.kind.length_m, v.kind.width_m, v.kind.height_m);
        let mut out = [[0.0; 3]; 8];
        let mut i = 0;
        for dz in [0.0, l] {
            for du in [-w / 2.0, w / 2.0] {
                for hh in [0.0, h] {
                    out[i] = [u + du, hh, v.z_m + dz];
                    i += 1;
                }
            }
        }
        out
    }

    /// Silhouette polygon of a vehicle in the image.
    pub fn outline(&self, v: &PlacedVehicle) -> Vec<Point> {
        let pts: Vec<Point> = self
            .box_corners(v)
            .iter()
            .map(|c| self.project(c[0], c[1], c[2]))
            .collect();
        convex_hull(&pts)
    }

    /// Cast shadow polygon on the road, for one sun direction.
    fn shadow_outline_sun(&self, v: &PlacedVehicle, sun: [f64; 2]) -> Vec<Point> {
        let pts: Vec<Point> = self
            .box_corners(v)
            .iter()
            .map(|c| self.project(c[0] + sun[0] * c[1], 0.0, c[2] + sun[1] * c[1]))
            .collect();
        convex_hull(&pts)
    }

    /// A window `[x0, y0, x1, y1]` containing the vehicle and its shadow with a margin of
    /// `margin_m` metres; each coordinate is the projection of one moving road point, so
    /// for constant speed it follows thesis eq. 2.1 exactly.
    pub fn window(&self, v: &PlacedVehicle, margin_m: f64) -> [f64; 4] {
        let c = &self.config;
        let u = self.lane_u(v.lane);
        let (l, w, h) = (v.kind.length_m, v.kind.width_m, v.kind.height_m);
        let pen = 0.25 * h;
        let u_min = u - w / 2.0 + (c.sun[0] * h).min(0.0) - margin_m - pen;
        let u_max = u + w / 2.0 + (c.sun[0] * h).max(0.0) + margin_m + pen;
        let z_near = v.z_m - margin_m;
        let z_far = v.z_m + l + margin_m + (c.sun[1] * h).max(0.0) + pen;
        let zl = if u_min < c.camera_lateral_m {
            z_near
        } else {
            z_far
        };
        let zr = if u_max > c.camera_lateral_m {
            z_near
        } else {
            z_far
        };
        let x0 = self.project(u_min, 0.0, zl)[0];
        let x1 = self.project(u_max, 0.0, zr)[0];
        let y1 = self.project(u, 0.0, z_near)[1];
        let y0 = self.project(u, h + margin_m, z_far)[1];
        [x0, y0, x1, y1]
    }

    pub(super) fn faces(&self, v: &PlacedVehicle) -> Faces {
        let k = &v.kind;
        let u = self.lane_u(v.lane);
        let (l, w, h, z) = (k.length_m, k.width_m, k.height_m, v.z_m);
        let p = |du: f64, hh: f64, dz: f64| self.project(u + du, hh, z + dz);
        let front = vec![
            p(-w / 2.0, 0.0, 0.0),
            p(w / 2.0, 0.0, 0.0),
            p(w / 2.0, h, 0.0),
            p(-w / 2.0, h, 0.0),
        ];
        let roof = vec![
            p(-w / 2.0, h, 0.0),
            p(w / 2.0, h, 0.0),
            p(w / 2.0, h, l),
            p(-w / 2.0, h, l),
        ];
        let mut sides = vec![];
        let cam = self.config.camera_lateral_m;
        for s in [-1.0, 1.0] {
            let us = u + s * w / 2.0;
            if (s < 0.0 && cam < us) || (s > 0.0 && cam > us) {
                let du = s * w / 2.0;
                sides.push(vec![
                    p(du, 0.0, 0.0),
                    p(du, 0.0, l),
                    p(du, h, l),
                    p(du, h, 0.0),
                ]);
            }
        }
        Faces {
            hull: self.outline(v),
            front,
            roof,
            sides,
        }
    }

    /// Shadow polygons of a vehicle: sun directions spread around the nominal one (soft shadows).
    pub(super) fn shadow_polys(&self, v: &PlacedVehicle) -> Vec<Vec<Point>> {
        let c = &self.config;
        [0.85, 1.0, 1.15, 1.3]
            .iter()
            .map(|s| self.shadow_outline_sun(v, [c.sun[0] * s, c.sun[1] * s]))
            .collect()
    }
}

pub(super) struct Faces {
    pub(super) hull: Vec<Point>,
    pub(super) front: Vec<Point>,
    pub(super) roof: Vec<Point>,
    pub(super) sides: Vec<Vec<Point>>,
}

/// True when the point is farther than the pixel's half-diagonal (plus a margin) from every
/// edge of `poly`: then every sample of the pixel lies on the same side as its centre.
pub(super) fn far_from_boundary(poly: &[Point], x: f64, y: f64) -> bool {
    const R2: f64 = 0.75 * 0.75;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[j], poly[i]);
        j = i;
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((x - a[0]) * dx + (y - a[1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ey) = (a[0] + t * dx - x, a[1] + t * dy - y);
        if ex * ex + ey * ey <= R2 {
            return false;
        }
    }
    true
}

pub(super) fn bounds_union(polys: &[Vec<Point>]) -> Option<(f64, f64, f64, f64)> {
    let mut out: Option<(f64, f64, f64, f64)> = None;
    for p in polys {
        if let Some(b) = polygon_bounds(p) {
            out = Some(match out {
                None => b,
                Some(o) => (o.0.min(b.0), o.1.min(b.1), o.2.max(b.2), o.3.max(b.3)),
            });
        }
    }
    out
}

pub(super) fn clip_box(
    b: (f64, f64, f64, f64),
    w: usize,
    h: usize,
) -> (usize, usize, usize, usize) {
    let x0 = (b.0.floor() - 1.0).clamp(0.0, w as f64) as usize;
    let y0 = (b.1.floor() - 1.0).clamp(0.0, h as f64) as usize;
    let x1 = (b.2.ceil() + 2.0).clamp(0.0, w as f64) as usize;
    let y1 = (b.3.ceil() + 2.0).clamp(0.0, h as f64) as usize;
    (x0, y0, x1, y1)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::traffic::{TrafficSceneConfig, VehicleKind};

    /// A car of the first palette kind, shared by the traffic modules' tests.
    pub(in crate::traffic) fn car(z: f64, lane: usize) -> PlacedVehicle {
        PlacedVehicle {
            id: 7,
            kind: VehicleKind::palette(1).remove(0),
            lane,
            z_m: z,
        }
    }

    #[test]
    fn nearer_vehicles_are_bigger_and_lower_in_the_image() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        let far = polygon_bounds(&s.outline(&car(40.0, 1))).unwrap();
        let near = polygon_bounds(&s.outline(&car(20.0, 1))).unwrap();
        assert!((near.2 - near.0) > 1.8 * (far.2 - far.0));
        assert!(near.3 > far.3);
    }

    #[test]
    fn the_window_contains_the_silhouette_and_the_shadow() {
        let s = TrafficScene::new(TrafficSceneConfig::default());
        for lane in 0..3 {
            for z in [15.0, 30.0, 60.0] {
                let v = car(z, lane);
                let w = s.window(&v, 0.3);
                let mut pts = s.outline(&v);
                pts.extend(
                    s.shadow_outline_sun(&v, [s.config.sun[0] * 1.3, s.config.sun[1] * 1.3]),
                );
                for p in pts {
                    assert!(
                        p[0] >= w[0] && p[0] <= w[2] && p[1] >= w[1] && p[1] <= w[3],
                        "lane {lane} z {z}: {p:?} {w:?}"
                    );
                }
            }
        }
    }
}
