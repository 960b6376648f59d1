//! Pixel selection by triangle classification (thesis §3.4.1.3, Figure 3.17):
//! a triangle with a vertex on a bone belongs to that bone's part and is
//! confident; otherwise its two nearest bones (centroid to bone distance)
//! decide: same part → confident, different parts → uncertain.

use crate::mesh::{Mesh, VertexTag};
use crate::parts::{limb_part, Part};
use vsynth_skeleton::{SkeletonFrame, Topology};

/// The class of one mesh triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TriangleClass {
    /// The part the triangle belongs to (nearest bone's part).
    pub part: Part,
    /// The second candidate part (equals `part` when confident).
    pub second: Part,
    pub confident: bool,
}

/// Distance from `p` to segment `a`–`b`.
pub(crate) fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 1e-12 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

/// Bones of a skeleton as (limb j, parent point, child point).
pub(crate) fn bones(topology: &Topology, sk: &SkeletonFrame) -> Vec<(usize, [f64; 2], [f64; 2])> {
    let pt = |j: usize| {
        sk.joints
            .get(j)
            .copied()
            .flatten()
            .map(|p| [p[0] as f64, p[1] as f64])
    };
    (0..topology.len())
        .filter_map(|j| {
            let p = topology.parent(j)?;
            limb_part(j)?;
            Some((j, pt(p)?, pt(j)?))
        })
        .collect()
}

/// Classify every triangle of `mesh` against its skeleton.
pub fn classify(mesh: &Mesh, topology: &Topology, sk: &SkeletonFrame) -> Vec<TriangleClass> {
    let bones = bones(topology, sk);
    mesh.triangles
        .iter()
        .map(|t| {
            let mut on: Vec<Part> = Vec::new();
            for &v in t {
                if let VertexTag::Bone(j) = mesh.tags[v] {
                    if let Some(p) = limb_part(j) {
                        if !on.contains(&p) {
                            on.push(p);
                        }
                    }
                }
            }
            match on.len() {
                1 => {
                    return TriangleClass {
                        part: on[0],
                        second: on[0],
                        confident: true,
                    }
                }
                n if n >= 2 => {
                    return TriangleClass {
                        part: on[0],
                        second: on[1],
                        confident: false,
                    }
                }
                _ => {}
            }
            let v = t.map(|i| mesh.vertices[i]);
            let c = [
                (v[0][0] + v[1][0] + v[2][0]) / 3.0,
                (v[0][1] + v[1][1] + v[2][1]) / 3.0,
            ];
            let mut best = [(f64::INFINITY, Part::Torso); 2];
            for &(j, a, b) in &bones {
                let d = segment_distance(c, a, b);
                let part = limb_part(j).unwrap_or(Part::Torso);
                if d < best[0].0 {
                    best[1] = best[0];
                    best[0] = (d, part);
                } else if d < best[1].0 {
                    best[1] = (d, part);
                }
            }
            let second = if best[1].0.is_finite() {
                best[1].1
            } else {
                best[0].1
            };
            TriangleClass {
                part: best[0].1,
                second,
                confident: best[0].1 == second,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{build_mesh, MeshParams};
    use crate::segment::{segment, SpriteSource};
    use vsynth_scenes::wardrobe;
    use vsynth_skeleton::human21;

    #[test]
    fn limbs_are_confident_and_the_armpit_is_uncertain() {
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
        let cls = classify(&m, &human21(), &sk);
        let at = |p: [f32; 2]| -> TriangleClass {
            let i = m
                .triangles
                .iter()
                .position(|t| {
                    let v = t.map(|i| m.vertices[i]);
                    crate::mesh::barycentric(&v, [p[0] as f64, p[1] as f64])
                        .is_some_and(|b| b.iter().all(|&x| x >= -1e-9))
                })
                .expect("point in mesh");
            cls[i]
        };
        let mid = |a: usize, b: usize| {
            [
                (shot.pose[a][0] + shot.pose[b][0]) / 2.0,
                (shot.pose[a][1] + shot.pose[b][1]) / 2.0,
            ]
        };
        let fore = at(mid(6, 7));
        assert_eq!((fore.part, fore.confident), (Part::LeftArm, true));
        let shin = at(mid(14, 15));
        assert_eq!((shin.part, shin.confident), (Part::LeftLeg, true));
        assert!(cls.iter().any(|c| !c.confident));
    }
}
