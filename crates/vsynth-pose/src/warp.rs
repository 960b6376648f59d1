//! Placement of an input sprite in target space (thesis §3.4.2, Figure 3.18):
//! mesh vertices follow their nearest bone's similarity transform (source bone
//! → target bone), optionally refined by ARAP with the joints as handles, and
//! the deformed mesh is rendered into a target-space layer that remembers, per
//! pixel, which triangle (hence part and confidence) it came from.

use crate::arap::{Arap, ArapParams};
use crate::classify::{bones, segment_distance, TriangleClass};
use crate::mesh::{barycentric, for_each_pixel, Mesh};
use image::RgbImage;
use vsynth_core::geometry::BinaryMask;
use vsynth_skeleton::{SkeletonFrame, Topology};

/// One input rendered in target space.
#[derive(Debug, Clone)]
pub struct Layer {
    pub width: usize,
    pub height: usize,
    /// Colour (0–1) per pixel, `None` where the input's mesh does not land.
    pub colour: Vec<Option<[f32; 3]>>,
    /// Triangle index per pixel (`u32::MAX` where empty).
    pub triangle: Vec<u32>,
}

/// Target positions of the mesh vertices by bone skinning: each vertex moves
/// with the similarity transform of its nearest source bone.
pub fn skin(
    mesh: &Mesh,
    topology: &Topology,
    src: &SkeletonFrame,
    dst: &SkeletonFrame,
) -> Vec<[f64; 2]> {
    let sb = bones(topology, src);
    let db = bones(topology, dst);
    mesh.vertices
        .iter()
        .map(|&p| {
            let mut best = (f64::INFINITY, None);
            for (k, &(_, a, b)) in sb.iter().enumerate() {
                let d = segment_distance(p, a, b);
                if d < best.0 {
                    best = (d, Some(k));
                }
            }
            let Some(k) = best.1 else { return p };
            let (j, a, b) = sb[k];
            let Some(&(_, c, d)) = db.iter().find(|x| x.0 == j) else {
                return p;
            };
            // Complex-number similarity z ↦ c + (z − a)·(d − c)/(b − a).
            let e = [b[0] - a[0], b[1] - a[1]];
            let f = [d[0] - c[0], d[1] - c[1]];
            let l2 = e[0] * e[0] + e[1] * e[1];
            let q = [p[0] - a[0], p[1] - a[1]];
            if l2 < 1e-9 {
                return [c[0] + q[0], c[1] + q[1]];
            }
            let r = [
                (f[0] * e[0] + f[1] * e[1]) / l2,
                (f[1] * e[0] - f[0] * e[1]) / l2,
            ];
            [
                c[0] + r[0] * q[0] - r[1] * q[1],
                c[1] + r[0] * q[1] + r[1] * q[0],
            ]
        })
        .collect()
}

/// Deform `mesh` into the target pose: skinning, then (when `handles` is not
/// empty) ARAP with those joints' vertices pinned to the target joints.
/// Returns the positions and the mean handle residual (pixels).
pub fn place(
    input: usize,
    mesh: &Mesh,
    topology: &Topology,
    src: &SkeletonFrame,
    dst: &SkeletonFrame,
    handles: &[usize],
) -> Result<(Vec<[f64; 2]>, f64), crate::PoseError> {
    let guide = skin(mesh, topology, src, dst);
    let mut hv = Vec::new();
    let mut targets = Vec::new();
    for &j in handles {
        if let (Some(v), Some(Some(t))) = (mesh.joint_vertex(j), dst.joints.get(j)) {
            hv.push(v);
            targets.push([t[0] as f64, t[1] as f64]);
        }
    }
    if hv.is_empty() {
        return Ok((guide, 0.0));
    }
    let err = |reason: String| crate::PoseError::Arap { input, reason };
    let arap =
        Arap::new(&mesh.vertices, &mesh.triangles, &hv, ArapParams::default()).map_err(err)?;
    let out = arap.deform(&targets, &guide).map_err(err)?;
    let res = arap.handle_residual(&out, &targets);
    Ok((out, res))
}

/// Render `mesh` (rest positions in `image`) at `deformed` positions into a
/// `width × height` layer; triangles are drawn part layer by part layer so arms
/// end up over the torso. Source pixels outside `mask` are not copied.
#[allow(clippy::too_many_arguments)]
pub fn render_layer(
    image: &RgbImage,
    mask: &BinaryMask,
    mesh: &Mesh,
    classes: &[TriangleClass],
    deformed: &[[f64; 2]],
    width: usize,
    height: usize,
    max_stretch: f64,
) -> Layer {
    let mut layer = Layer {
        width,
        height,
        colour: vec![None; width * height],
        triangle: vec![u32::MAX; width * height],
    };
    let mut order: Vec<usize> = (0..mesh.triangles.len()).collect();
    order.sort_by_key(|&t| classes[t].part.layer());
    let (iw, ih) = (image.width() as f64, image.height() as f64);
    for t in order {
        let tri = mesh.triangles[t];
        let dv = tri.map(|i| deformed[i]);
        let sv = tri.map(|i| mesh.vertices[i]);
        // Triangles torn by the placement (typically between a moved limb and
        // the torso of a part not taken from this input) would smear slivers.
        if stretch(&sv, &dv) > max_stretch {
            continue;
        }
        let px = &mut layer;
        for_each_pixel(&dv, width, height, |x, y| {
            let Some(b) = barycentric(&dv, [x as f64, y as f64]) else {
                return;
            };
            let sx = b[0] * sv[0][0] + b[1] * sv[1][0] + b[2] * sv[2][0];
            let sy = b[0] * sv[0][1] + b[1] * sv[1][1] + b[2] * sv[2][1];
            if sx < 0.0 || sy < 0.0 || sx > iw - 1.0 || sy > ih - 1.0 {
                return;
            }
            if !mask.get(sx.round() as usize, sy.round() as usize) {
                return;
            }
            let k = y * width + x;
            px.colour[k] = Some(vsynth_core::imgproc::sample_rgb(image, sx, sy));
            px.triangle[k] = t as u32;
        });
    }
    layer
}

/// Largest edge-length ratio (deformed / rest, or its inverse) of a triangle;
/// infinite when the triangle flipped.
fn stretch(rest: &[[f64; 2]; 3], def: &[[f64; 2]; 3]) -> f64 {
    let signed = |v: &[[f64; 2]; 3]| {
        (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1])
    };
    if signed(rest) * signed(def) <= 0.0 {
        return f64::INFINITY;
    }
    let len = |v: &[[f64; 2]; 3], a: usize, b: usize| {
        ((v[a][0] - v[b][0]).powi(2) + (v[a][1] - v[b][1]).powi(2)).sqrt()
    };
    let mut worst: f64 = 1.0;
    for (a, b) in [(0, 1), (1, 2), (2, 0)] {
        let (l0, l1) = (len(rest, a, b).max(1e-9), len(def, a, b).max(1e-9));
        worst = worst.max(l1 / l0).max(l0 / l1);
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classify::classify;
    use crate::mesh::{build_mesh, MeshParams};
    use crate::segment::{segment, SpriteSource};
    use vsynth_scenes::wardrobe;
    use vsynth_skeleton::human21;

    #[test]
    fn placing_an_input_on_its_own_skeleton_reproduces_the_image() {
        let s = wardrobe::scene(100, 120, 2);
        let shot = &s.inputs[1];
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
        let (pos, res) = place(0, &m, &human21(), &sk, &sk, &(0..21).collect::<Vec<_>>()).unwrap();
        assert!(res < 0.01, "{res}");
        let layer = render_layer(&shot.image, &mask, &m, &cls, &pos, 100, 120, 2.5);
        let (mut n, mut err) = (0usize, 0f64);
        for (k, c) in layer.colour.iter().enumerate() {
            if let Some(c) = c {
                let p = shot.image.get_pixel((k % 100) as u32, (k / 100) as u32);
                err += (c[0] as f64 * 255.0 - p[0] as f64).abs();
                n += 1;
            }
        }
        assert!(n as f64 > 0.9 * mask.count() as f64);
        assert!(err / (n as f64) < 2.0, "mean error {}", err / n as f64);
    }

    #[test]
    fn skinning_moves_a_forearm_point_with_its_bone() {
        let s = wardrobe::scene(100, 120, 2);
        let (a, b) = (&s.inputs[0], &s.inputs[1]);
        let sa = SkeletonFrame::from_points(&a.pose);
        let sb = SkeletonFrame::from_points(&b.pose);
        let mid = |p: &vsynth_scenes::puppet::Pose| {
            [
                ((p[10][0] + p[11][0]) / 2.0) as f64,
                ((p[10][1] + p[11][1]) / 2.0) as f64,
            ]
        };
        let mesh = Mesh {
            vertices: vec![mid(&a.pose)],
            tags: vec![crate::mesh::VertexTag::Refined],
            triangles: vec![],
        };
        let out = skin(&mesh, &human21(), &sa, &sb);
        let want = mid(&b.pose);
        assert!((out[0][0] - want[0]).abs() < 1e-3 && (out[0][1] - want[1]).abs() < 1e-3);
    }
}
