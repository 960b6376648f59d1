//! Hartley data standardisation of 2-D points [Hartley 97] (thesis §4.3.2.1, §4.3.2.4).

use nalgebra::Matrix3;

use crate::CoreError;

/// A similarity `T` with `T·[x,y,1]ᵀ` standardised, and its inverse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Standardization {
    pub t: Matrix3<f64>,
    pub t_inv: Matrix3<f64>,
}

impl Standardization {
    /// Apply `T` to a point.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let s = self.t[(0, 0)];
        [s * p[0] + self.t[(0, 2)], s * p[1] + self.t[(1, 2)]]
    }
}

/// Translate the centroid of `points` to the origin and scale so the mean
/// distance from it is √2. Needs at least one point with finite coordinates
/// and not all points identical.
pub fn standardize(points: &[[f64; 2]]) -> Result<Standardization, CoreError> {
    if points.is_empty() {
        return Err(CoreError::invalid("points", "at least one point", 0));
    }
    if points
        .iter()
        .any(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return Err(CoreError::invalid(
            "points",
            "finite coordinates",
            "NaN or infinity",
        ));
    }
    let n = points.len() as f64;
    let cx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let mean_d = points
        .iter()
        .map(|p| ((p[0] - cx).powi(2) + (p[1] - cy).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    if mean_d <= 1e-12 {
        return Err(CoreError::invalid(
            "points",
            "points that are not all identical",
            "coincident points",
        ));
    }
    let s = std::f64::consts::SQRT_2 / mean_d;
    let t = Matrix3::new(s, 0.0, -s * cx, 0.0, s, -s * cy, 0.0, 0.0, 1.0);
    let t_inv = Matrix3::new(1.0 / s, 0.0, cx, 0.0, 1.0 / s, cy, 0.0, 0.0, 1.0);
    Ok(Standardization { t, t_inv })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardised_points_have_zero_centroid_and_mean_distance_sqrt2() {
        let pts = [[10.0, 20.0], [30.0, 20.0], [10.0, 60.0], [50.0, 80.0]];
        let st = standardize(&pts).unwrap();
        let q: Vec<[f64; 2]> = pts.iter().map(|p| st.apply(*p)).collect();
        let cx: f64 = q.iter().map(|p| p[0]).sum::<f64>() / 4.0;
        let cy: f64 = q.iter().map(|p| p[1]).sum::<f64>() / 4.0;
        let md: f64 = q
            .iter()
            .map(|p| (p[0].powi(2) + p[1].powi(2)).sqrt())
            .sum::<f64>()
            / 4.0;
        assert!(cx.abs() < 1e-12 && cy.abs() < 1e-12);
        assert!((md - 2f64.sqrt()).abs() < 1e-12);
        assert!((st.t * st.t_inv - Matrix3::identity()).norm() < 1e-12);
    }

    #[test]
    fn coincident_or_missing_points_are_rejected() {
        assert!(standardize(&[]).is_err());
        assert!(standardize(&[[1.0, 1.0], [1.0, 1.0]]).is_err());
        assert!(standardize(&[[f64::NAN, 1.0], [2.0, 1.0]]).is_err());
    }
}
