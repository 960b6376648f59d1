//! Edge-aware sprite mesh (thesis §3.4.1.2, Figure 3.16): a constrained
//! Delaunay triangulation (spade) whose outer vertices lie on the simplified
//! sprite silhouette, whose inner vertices are constrained to the skeleton
//! bones and to edge points of directional Sobel filters, refined by inserting
//! centroids into triangles whose colour is not roughly uniform (small triangles
//! where the texture is busy, large where it is flat).

use crate::PoseError;
use image::RgbImage;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};
use vsynth_core::geometry::{
    connected_components, douglas_peucker, erode, trace_outer_contour, BinaryMask,
};
use vsynth_skeleton::{SkeletonFrame, Topology};

/// Mesh-building parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshParams {
    /// Douglas–Peucker tolerance of the silhouette polygon (pixels, > 0).
    pub boundary_eps: f64,
    /// Spacing of the vertices placed along each bone (pixels, >= 2).
    pub bone_step: f64,
    /// Side of the cells in which one Sobel edge point may be placed (pixels, >= 2).
    pub edge_cell: usize,
    /// Minimum Sobel gradient magnitude (of 0–255 luma) for an edge point.
    pub edge_threshold: f32,
    /// Triangles whose colour standard deviation (0–255) exceeds this are split.
    pub colour_std: f32,
    /// Triangles smaller than this (pixels²) are never split.
    pub min_area: f64,
    /// Refinement rounds.
    pub refine_rounds: usize,
    /// Upper bound on vertices (refinement stops there).
    pub max_vertices: usize,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self {
            boundary_eps: 1.5,
            bone_step: 6.0,
            edge_cell: 10,
            edge_threshold: 120.0,
            colour_std: 14.0,
            min_area: 24.0,
            refine_rounds: 3,
            max_vertices: 6000,
        }
    }
}

impl MeshParams {
    pub(crate) fn validate(&self) -> Result<(), PoseError> {
        if !(self.boundary_eps > 0.0 && self.boundary_eps.is_finite()) {
            return Err(PoseError::invalid(
                "mesh.boundary_eps",
                "> 0",
                self.boundary_eps,
            ));
        }
        if !(self.bone_step >= 2.0 && self.bone_step.is_finite()) {
            return Err(PoseError::invalid("mesh.bone_step", ">= 2", self.bone_step));
        }
        if self.edge_cell < 2 {
            return Err(PoseError::invalid("mesh.edge_cell", ">= 2", self.edge_cell));
        }
        if self.max_vertices < 16 {
            return Err(PoseError::invalid(
                "mesh.max_vertices",
                ">= 16",
                self.max_vertices,
            ));
        }
        Ok(())
    }
}

/// Where a mesh vertex came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VertexTag {
    Boundary,
    /// Exactly at joint `j`.
    Joint(usize),
    /// On the bone of limb `j` (from `parent(j)` to `j`), between its joints.
    Bone(usize),
    Edge,
    Refined,
}

/// A triangle mesh over one sprite.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub vertices: Vec<[f64; 2]>,
    pub tags: Vec<VertexTag>,
    /// Counter-clockwise or clockwise vertex triples, all inside the sprite.
    pub triangles: Vec<[usize; 3]>,
}

impl Mesh {
    /// The vertex placed at joint `j`, if the joint lies inside the sprite.
    pub fn joint_vertex(&self, j: usize) -> Option<usize> {
        self.tags.iter().position(|t| *t == VertexTag::Joint(j))
    }
}

type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

fn inside(mask: &BinaryMask, x: f64, y: f64) -> bool {
    mask.get_or_false(x.round() as isize, y.round() as isize)
}

/// Build the mesh of one sprite (`mask`, largest component) with its skeleton.
pub fn build_mesh(
    input: usize,
    image: &RgbImage,
    mask: &BinaryMask,
    topology: &Topology,
    skeleton: &SkeletonFrame,
    params: &MeshParams,
) -> Result<Mesh, PoseError> {
    let fail = |e: spade::InsertionError| PoseError::InvalidInput {
        field: format!("inputs[{input}]"),
        expected: "finite mesh coordinates".into(),
        got: format!("{e:?}"),
    };
    let mut cdt = Cdt::new();
    let mut tags: Vec<(usize, VertexTag)> = Vec::new();
    let add = |cdt: &mut Cdt, tags: &mut Vec<(usize, VertexTag)>, p: [f64; 2], tag: VertexTag| {
        cdt.insert(Point2::new(p[0], p[1])).inspect(|h| {
            let i = h.index();
            if let Some(t) = tags.iter_mut().find(|t| t.0 == i) {
                // Joints and bones win over other tags at the same place.
                if matches!(tag, VertexTag::Joint(_))
                    || matches!(t.1, VertexTag::Boundary | VertexTag::Edge)
                {
                    t.1 = tag;
                }
            } else {
                tags.push((i, tag));
            }
        })
    };
    // Silhouette polygon.
    let (labels, comps) = connected_components(mask, true);
    let big = comps
        .iter()
        .max_by_key(|c| c.area)
        .ok_or(PoseError::EmptySprite {
            input,
            method: "mesh",
        })?;
    let contour = trace_outer_contour(mask, big.seed);
    let _ = labels;
    let poly = douglas_peucker(&contour, params.boundary_eps, true);
    let mut prev = None;
    let mut first = None;
    for p in &poly {
        let h = add(&mut cdt, &mut tags, *p, VertexTag::Boundary).map_err(fail)?;
        if let Some(q) = prev {
            if q != h {
                cdt.try_add_constraint(q, h);
            }
        }
        first.get_or_insert(h);
        prev = Some(h);
    }
    if let (Some(a), Some(b)) = (prev, first) {
        if a != b {
            cdt.try_add_constraint(a, b);
        }
    }
    // Joints and bones (constraint chains along each bone inside the sprite).
    let joint = |j: usize| {
        skeleton
            .joints
            .get(j)
            .copied()
            .flatten()
            .map(|p| [p[0] as f64, p[1] as f64])
    };
    for j in 0..topology.len() {
        if let Some(p) = joint(j) {
            if inside(mask, p[0], p[1]) {
                add(&mut cdt, &mut tags, p, VertexTag::Joint(j)).map_err(fail)?;
            }
        }
    }
    for j in 0..topology.len() {
        let (Some(par), Some(b)) = (topology.parent(j), joint(j)) else {
            continue;
        };
        let Some(a) = joint(par) else { continue };
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len / params.bone_step).ceil().max(1.0) as usize;
        let mut prev = None;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            if !inside(mask, p[0], p[1]) {
                prev = None;
                continue;
            }
            let tag = if s == 0 {
                VertexTag::Joint(par)
            } else if s == steps {
                VertexTag::Joint(j)
            } else {
                VertexTag::Bone(j)
            };
            let h = add(&mut cdt, &mut tags, p, tag).map_err(fail)?;
            if let Some(q) = prev {
                if q != h {
                    cdt.try_add_constraint(q, h);
                }
            }
            prev = Some(h);
        }
    }
    // Edge points: the strongest directional-Sobel response per cell inside the sprite.
    let inner = erode(mask, 2);
    let (w, h) = (mask.width, mask.height);
    let luma = |x: usize, y: usize| -> f32 {
        let p = image.get_pixel(x as u32, y as u32);
        0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
    };
    let c = params.edge_cell;
    let mut edge_pts = Vec::new();
    for cy in (1..h.saturating_sub(1)).step_by(c) {
        for cx in (1..w.saturating_sub(1)).step_by(c) {
            let mut best = (params.edge_threshold, None);
            for y in cy..(cy + c).min(h - 1) {
                for x in cx..(cx + c).min(w - 1) {
                    if !inner.get(x, y) {
                        continue;
                    }
                    let gx = luma(x + 1, y - 1) + 2.0 * luma(x + 1, y) + luma(x + 1, y + 1)
                        - luma(x - 1, y - 1)
                        - 2.0 * luma(x - 1, y)
                        - luma(x - 1, y + 1);
                    let gy = luma(x - 1, y + 1) + 2.0 * luma(x, y + 1) + luma(x + 1, y + 1)
                        - luma(x - 1, y - 1)
                        - 2.0 * luma(x, y - 1)
                        - luma(x + 1, y - 1);
                    let m = (gx * gx + gy * gy).sqrt();
                    if m > best.0 {
                        best = (m, Some([x as f64, y as f64]));
                    }
                }
            }
            if let Some(p) = best.1 {
                edge_pts.push(p);
            }
        }
    }
    for p in edge_pts {
        add(&mut cdt, &mut tags, p, VertexTag::Edge).map_err(fail)?;
    }
    // Colour-driven refinement.
    for _ in 0..params.refine_rounds {
        if cdt.num_vertices() >= params.max_vertices {
            break;
        }
        let mut new_pts = Vec::new();
        for f in cdt.inner_faces() {
            let v = f.vertices().map(|v| {
                let p = v.position();
                [p.x, p.y]
            });
            let cen = [
                (v[0][0] + v[1][0] + v[2][0]) / 3.0,
                (v[0][1] + v[1][1] + v[2][1]) / 3.0,
            ];
            if !inside(mask, cen[0], cen[1]) || tri_area(&v) < params.min_area {
                continue;
            }
            if colour_std(image, mask, &v) > params.colour_std {
                new_pts.push(cen);
            }
        }
        if new_pts.is_empty() {
            break;
        }
        for p in new_pts {
            if cdt.num_vertices() >= params.max_vertices {
                break;
            }
            add(&mut cdt, &mut tags, p, VertexTag::Refined).map_err(fail)?;
        }
    }
    // Keep the triangles inside the sprite; compact the vertices they use.
    let mut remap = vec![usize::MAX; cdt.num_vertices()];
    let mut vertices = Vec::new();
    let mut vtags = Vec::new();
    let mut triangles = Vec::new();
    let tag_of = |i: usize| {
        tags.iter()
            .find(|t| t.0 == i)
            .map_or(VertexTag::Refined, |t| t.1)
    };
    for f in cdt.inner_faces() {
        let vs = f.vertices();
        let p = vs.map(|v| [v.position().x, v.position().y]);
        let cen = [
            (p[0][0] + p[1][0] + p[2][0]) / 3.0,
            (p[0][1] + p[1][1] + p[2][1]) / 3.0,
        ];
        if !inside(mask, cen[0], cen[1]) || tri_area(&p) < 1e-6 {
            continue;
        }
        let mut t = [0usize; 3];
        for k in 0..3 {
            let i = vs[k].fix().index();
            if remap[i] == usize::MAX {
                remap[i] = vertices.len();
                vertices.push(p[k]);
                vtags.push(tag_of(i));
            }
            t[k] = remap[i];
        }
        triangles.push(t);
    }
    if triangles.is_empty() {
        return Err(PoseError::EmptySprite {
            input,
            method: "mesh",
        });
    }
    Ok(Mesh {
        vertices,
        tags: vtags,
        triangles,
    })
}

pub(crate) fn tri_area(v: &[[f64; 2]; 3]) -> f64 {
    0.5 * ((v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1]))
        .abs()
}

/// Colour standard deviation (averaged over channels, 0–255) of the sprite pixels in a triangle.
fn colour_std(image: &RgbImage, mask: &BinaryMask, v: &[[f64; 2]; 3]) -> f32 {
    let (mut n, mut s, mut s2) = (0f64, [0f64; 3], [0f64; 3]);
    for_each_pixel(v, mask.width, mask.height, |x, y| {
        if mask.get(x, y) {
            let p = image.get_pixel(x as u32, y as u32);
            n += 1.0;
            for c in 0..3 {
                s[c] += p[c] as f64;
                s2[c] += (p[c] as f64).powi(2);
            }
        }
    });
    if n < 2.0 {
        return 0.0;
    }
    let var: f64 = (0..3)
        .map(|c| (s2[c] / n - (s[c] / n).powi(2)).max(0.0))
        .sum::<f64>()
        / 3.0;
    var.sqrt() as f32
}

/// Call `f(x, y)` for every pixel centre inside triangle `v` (clipped to `w × h`).
pub(crate) fn for_each_pixel(
    v: &[[f64; 2]; 3],
    w: usize,
    h: usize,
    mut f: impl FnMut(usize, usize),
) {
    let minx = v
        .iter()
        .map(|p| p[0])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let maxx = v
        .iter()
        .map(|p| p[0])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .min(w as f64 - 1.0);
    let miny = v
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let maxy = v
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .min(h as f64 - 1.0);
    if maxx < 0.0 || maxy < 0.0 {
        return;
    }
    let (maxx, maxy) = (maxx as usize, maxy as usize);
    let d = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1]);
    if d.abs() < 1e-12 {
        return;
    }
    for y in miny..=maxy {
        for x in minx..=maxx {
            let (px, py) = (x as f64, y as f64);
            let b1 =
                ((px - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (py - v[0][1])) / d;
            let b2 =
                ((v[1][0] - v[0][0]) * (py - v[0][1]) - (px - v[0][0]) * (v[1][1] - v[0][1])) / d;
            let b0 = 1.0 - b1 - b2;
            let e = -1e-9;
            if b0 >= e && b1 >= e && b2 >= e {
                f(x, y);
            }
        }
    }
}

/// Barycentric coordinates of `p` in triangle `v` (None when degenerate).
pub(crate) fn barycentric(v: &[[f64; 2]; 3], p: [f64; 2]) -> Option<[f64; 3]> {
    let d = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1]);
    if d.abs() < 1e-12 {
        return None;
    }
    let b1 = ((p[0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (p[1] - v[0][1])) / d;
    let b2 = ((v[1][0] - v[0][0]) * (p[1] - v[0][1]) - (p[0] - v[0][0]) * (v[1][1] - v[0][1])) / d;
    Some([1.0 - b1 - b2, b1, b2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::{segment, SpriteSource};
    use vsynth_scenes::wardrobe;
    use vsynth_skeleton::human21;

    #[test]
    fn the_mesh_covers_the_sprite_has_joint_vertices_and_is_finer_where_textured() {
        let s = wardrobe::scene(120, 150, 2);
        let shot = &s.inputs[0];
        let mask = segment(0, &shot.image, &SpriteSource::Mask(shot.mask.clone())).unwrap();
        let sk = SkeletonFrame::from_points(&shot.pose);
        let m = build_mesh(
            0,
            &shot.image,
            &mask,
            &human21(),
            &sk,
            &MeshParams::default(),
        )
        .unwrap();
        // Triangles cover (almost) exactly the sprite.
        let area: f64 = m
            .triangles
            .iter()
            .map(|t| tri_area(&[m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]]))
            .sum();
        let px = mask.count() as f64;
        assert!(
            (area - px).abs() < 0.2 * px,
            "mesh area {area} vs sprite {px}"
        );
        // Pelvis, neck and the raised left elbow are exact vertices.
        for j in [0, 2, 6] {
            let v = m.joint_vertex(j).expect("joint vertex");
            assert!((m.vertices[v][0] - shot.pose[j][0] as f64).abs() < 1e-9);
        }
        // Bone vertices exist on the spine.
        assert!(m.tags.contains(&VertexTag::Bone(1)));
        let vertices_before = m.vertices.len();
        let flat = MeshParams {
            colour_std: 1e9,
            ..MeshParams::default()
        };
        let coarse = build_mesh(0, &shot.image, &mask, &human21(), &sk, &flat).unwrap();
        assert!(coarse.vertices.len() < vertices_before);
    }
}
