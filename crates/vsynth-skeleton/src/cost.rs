//! The skeleton matching cost, thesis §3.3.2 eqs. 3.1–3.3.
//!
//! `C(S,T) = α Σ [angle(L_Si, L_Si+1) − angle(L_Ti, L_Ti+1)]² + β Σ [|L_Si|/|L_Si+1| − |L_Ti|/|L_Ti+1|]²`
//! over pairs of adjacent limbs ([`Topology::adjacent_limb_pairs`]). Only
//! angles between limbs and length ratios enter — never absolute positions —
//! so the cost is invariant to translation, scale and in-plane rotation of
//! the whole figure.

use rayon::prelude::*;

use crate::SkeletonError;
use crate::{SkeletonFrame, SkeletonSequence, Topology};

/// Weights of eq. 3.3.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostParams {
    /// α: weight of the squared angle differences (radians²).
    pub angle_weight: f32,
    /// β: weight of the squared length-ratio differences.
    pub length_weight: f32,
    /// Ratios are clamped to this value so a foreshortened (near zero) limb
    /// cannot dominate the cost.
    pub max_ratio: f32,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            angle_weight: 1.0,
            length_weight: 0.5,
            max_ratio: 4.0,
        }
    }
}

impl CostParams {
    /// Check the weights (the only check of their bounds); errors name the
    /// field as `cost.<name>`.
    pub fn validate(&self) -> Result<(), SkeletonError> {
        for (n, v) in [
            ("angle_weight", self.angle_weight),
            ("length_weight", self.length_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SkeletonError::invalid(
                    format!("cost.{n}"),
                    "a finite non-negative number",
                    v,
                ));
            }
        }
        if !(self.max_ratio.is_finite() && self.max_ratio > 0.0) {
            return Err(SkeletonError::invalid(
                "cost.max_ratio",
                "a positive number",
                self.max_ratio,
            ));
        }
        Ok(())
    }
}

/// Per-pose features: for each adjacent-limb pair its angle and length ratio;
/// NaN marks a pair with an unknown joint (skipped by the cost).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseFeatures {
    pub angles: Vec<f32>,
    pub ratios: Vec<f32>,
}

/// Features of every frame of a sequence.
pub fn sequence_features(seq: &SkeletonSequence, params: &CostParams) -> Vec<PoseFeatures> {
    let pairs = seq.topology.adjacent_limb_pairs();
    seq.frames
        .par_iter()
        .map(|f| pose_features(&seq.topology, &pairs, f, params))
        .collect()
}

/// Features of one pose (`pairs` from [`Topology::adjacent_limb_pairs`]).
pub fn pose_features(
    topology: &Topology,
    pairs: &[(usize, usize)],
    frame: &SkeletonFrame,
    params: &CostParams,
) -> PoseFeatures {
    let limb = |j: usize| -> Option<[f32; 2]> {
        let p = topology.parent(j)?;
        let a = frame.joints.get(j).copied().flatten()?;
        let b = frame.joints.get(p).copied().flatten()?;
        Some([a[0] - b[0], a[1] - b[1]])
    };
    let mut angles = Vec::with_capacity(pairs.len());
    let mut ratios = Vec::with_capacity(pairs.len());
    for &(a, b) in pairs {
        match (limb(a), limb(b)) {
            (Some(u), Some(v)) => {
                let cross = v[0] * u[1] - v[1] * u[0];
                let dot = u[0] * v[0] + u[1] * v[1];
                let la = (u[0] * u[0] + u[1] * u[1]).sqrt();
                let lb = (v[0] * v[0] + v[1] * v[1]).sqrt();
                angles.push(if la > 1e-6 && lb > 1e-6 {
                    cross.atan2(dot)
                } else {
                    0.0
                });
                ratios.push(if lb > 1e-6 {
                    (la / lb).min(params.max_ratio)
                } else {
                    params.max_ratio
                });
            }
            _ => {
                angles.push(f32::NAN);
                ratios.push(f32::NAN);
            }
        }
    }
    PoseFeatures { angles, ratios }
}

/// Eq. 3.3 on precomputed features; pairs unknown in either pose are skipped.
#[inline]
pub fn feature_cost(a: &PoseFeatures, b: &PoseFeatures, params: &CostParams) -> f32 {
    let mut ca = 0.0f32;
    let mut cl = 0.0f32;
    for i in 0..a.angles.len().min(b.angles.len()) {
        let mut d = a.angles[i] - b.angles[i];
        if d.is_nan() {
            continue;
        }
        if d > std::f32::consts::PI {
            d -= std::f32::consts::TAU;
        } else if d < -std::f32::consts::PI {
            d += std::f32::consts::TAU;
        }
        ca += d * d;
        let r = a.ratios[i] - b.ratios[i];
        cl += r * r;
    }
    params.angle_weight * ca + params.length_weight * cl
}

/// Eq. 3.3 between two poses of one topology.
pub fn skeleton_cost(
    topology: &Topology,
    a: &SkeletonFrame,
    b: &SkeletonFrame,
    params: &CostParams,
) -> f32 {
    let pairs = topology.adjacent_limb_pairs();
    feature_cost(
        &pose_features(topology, &pairs, a, params),
        &pose_features(topology, &pairs, b, params),
        params,
    )
}

/// A dense row-major `rows × cols` f32 matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct CostMatrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f32>,
}

impl CostMatrix {
    #[inline]
    pub fn row(&self, r: usize) -> &[f32] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }

    #[inline]
    pub fn get(&self, r: usize, c: usize) -> f32 {
        self.data[r * self.cols + c]
    }
}

/// `M[r][c] = scale · C(rows[r], cols[c])`, rows computed in parallel.
pub fn cost_matrix(
    rows: &[PoseFeatures],
    cols: &[PoseFeatures],
    params: &CostParams,
    scale: f32,
) -> CostMatrix {
    let nc = cols.len();
    let mut data = vec![0.0f32; rows.len() * nc];
    if nc > 0 {
        data.par_chunks_mut(nc)
            .zip(rows.par_iter())
            .for_each(|(out, r)| {
                for (o, c) in out.iter_mut().zip(cols) {
                    *o = scale * feature_cost(r, c, params);
                }
            });
    }
    CostMatrix {
        rows: rows.len(),
        cols: nc,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::human21;

    fn pose(seed: f32) -> SkeletonFrame {
        let pts: Vec<[f32; 2]> = (0..21)
            .map(|i| {
                let a = i as f32 * 0.7 + seed;
                [
                    100.0 + 40.0 * a.cos() + i as f32 * 3.0,
                    100.0 + 35.0 * a.sin(),
                ]
            })
            .collect();
        SkeletonFrame::from_points(&pts)
    }

    #[test]
    fn cost_ignores_translation_scale_and_rotation_but_sees_pose_changes() {
        let t = human21();
        let p = CostParams::default();
        let a = pose(0.0);
        let moved = SkeletonFrame::from_points(
            &a.joints
                .iter()
                .map(|q| {
                    let q = q.unwrap();
                    let (c, s) = (0.3f32.cos(), 0.3f32.sin());
                    [
                        2.5 * (c * q[0] - s * q[1]) + 40.0,
                        2.5 * (s * q[0] + c * q[1]) - 7.0,
                    ]
                })
                .collect::<Vec<_>>(),
        );
        assert!(skeleton_cost(&t, &a, &moved, &p) < 1e-6);
        assert!(skeleton_cost(&t, &a, &pose(0.4), &p) > 0.1);
        assert_eq!(skeleton_cost(&t, &a, &a, &p), 0.0);
    }

    #[test]
    fn unknown_joints_drop_only_the_pairs_they_touch() {
        let t = human21();
        let p = CostParams::default();
        let a = pose(0.0);
        let mut b = pose(0.0);
        b.joints[crate::joints::LEFT_HAND] = None;
        let fa = pose_features(&t, &t.adjacent_limb_pairs(), &b, &p);
        assert_eq!(fa.angles.iter().filter(|v| v.is_nan()).count(), 1);
        assert_eq!(skeleton_cost(&t, &a, &b, &p), 0.0);
    }
}
