//! The stored registration (thesis §4.3.2): what a registration run hands to
//! every later stage (§4.3.3–4.3.7), as a versioned JSON document.
//!
//! Version 1 is the format without a `version` field (every document written
//! so far); it is still written without one, so stored documents stay
//! byte-identical. A later format writes its number, and a reader refuses
//! documents newer than [`RegistrationDoc::VERSION`].

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::{BundleReport, Edge, MosaicBounds, Registration};
use crate::background::MosaicParams;
use crate::lens::RadialDistortion;
use crate::PanoramaError;

/// A homography as rows (frame pixel → reference pixel).
pub type HomographyRows = [[f64; 3]; 3];

/// The registration document: per-frame homographies (row-major, frame pixel
/// → reference pixel; `null` for unlinked frames), the lens and the
/// topology graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegistrationDoc {
    /// Format version; absent = 1.
    #[serde(default = "version_1", skip_serializing_if = "is_version_1")]
    pub version: u32,
    /// Reference frame (identity homography).
    pub reference: usize,
    /// Frame width and height, pixels.
    pub frame_size: (u32, u32),
    /// Frame → reference per frame; `None` for unlinked frames.
    pub homographies: Vec<Option<HomographyRows>>,
    /// Radial lens distortion `{k1, k2, center, radius}` (all zero without
    /// `radial_distortion`); the homographies act on pixels undistorted by it
    /// (`crate::lens`). Missing in older documents = no lens.
    #[serde(default)]
    pub lens: RadialDistortion,
    /// The tree solution before bundle adjustment.
    pub tree_homographies: Vec<Option<HomographyRows>>,
    /// The mosaic rectangle in reference coordinates.
    pub bounds: MosaicBounds,
    /// All accepted links.
    pub edges: Vec<Edge>,
    /// Parent of each frame in the final tree.
    pub parents: Vec<Option<usize>>,
    /// Frames that could not be linked.
    pub unlinked: Vec<usize>,
    /// Warnings of the registration run.
    pub warnings: Vec<String>,
    /// The bundle adjustment's residuals, when it ran.
    pub bundle: Option<BundleReport>,
}

fn version_1() -> u32 {
    1
}

fn is_version_1(v: &u32) -> bool {
    *v == 1
}

fn rows(m: &Matrix3<f64>) -> HomographyRows {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

impl RegistrationDoc {
    /// The format version this build writes and the newest it reads.
    pub const VERSION: u32 = 1;

    /// The document of a registration run.
    pub fn from_registration(r: &Registration) -> Self {
        let conv = |v: &[Option<Matrix3<f64>>]| v.iter().map(|h| h.as_ref().map(rows)).collect();
        Self {
            version: Self::VERSION,
            reference: r.reference,
            frame_size: r.frame_size,
            homographies: conv(&r.homographies),
            lens: r.lens,
            tree_homographies: conv(&r.tree_homographies),
            bounds: r.bounds,
            edges: r.edges.clone(),
            parents: r.parents.clone(),
            unlinked: r.unlinked.clone(),
            warnings: r.warnings.clone(),
            bundle: r.bundle,
        }
    }

    /// Parse a stored document; a document that is not one, or is of a newer
    /// version, is [`PanoramaError::Registration`].
    pub fn from_json(text: &str) -> Result<Self, PanoramaError> {
        let doc: Self = serde_json::from_str(text).map_err(|e| {
            PanoramaError::Registration(format!("not a panorama.register output: {e}"))
        })?;
        if doc.version == 0 || doc.version > Self::VERSION {
            return Err(PanoramaError::Registration(format!(
                "a registration document of version {}; this build reads versions 1..={}",
                doc.version,
                Self::VERSION
            )));
        }
        Ok(doc)
    }

    /// The document as JSON.
    pub fn to_json_value(&self) -> Result<serde_json::Value, PanoramaError> {
        serde_json::to_value(self).map_err(|e| PanoramaError::Registration(e.to_string()))
    }

    /// Check the document against the video it is to be used with: one
    /// homography per frame, a plausible lens, at least two registered frames.
    pub fn check_video(&self, frame_count: u64) -> Result<(), PanoramaError> {
        if self.homographies.len() as u64 != frame_count {
            return Err(PanoramaError::Registration(format!(
                "the registration covers {} frames but the video has {}",
                self.homographies.len(),
                frame_count
            )));
        }
        if !self.lens.is_identity() && !self.lens.is_plausible() {
            return Err(PanoramaError::Registration(format!(
                "the registration's lens (k1 = {}, k2 = {}) is not a plausible radial distortion",
                self.lens.k1, self.lens.k2
            )));
        }
        if self.homographies.iter().flatten().count() < 2 {
            return Err(PanoramaError::Registration(
                "fewer than two frames of the video were registered".into(),
            ));
        }
        Ok(())
    }

    /// The homographies as matrices.
    pub fn matrices(&self) -> Vec<Option<Matrix3<f64>>> {
        self.homographies
            .iter()
            .map(|h| {
                h.map(|r| {
                    Matrix3::new(
                        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1],
                        r[2][2],
                    )
                })
            })
            .collect()
    }

    /// Mosaic parameters that warp through the registration's lens.
    pub fn mosaic_params(&self) -> MosaicParams {
        MosaicParams {
            lens: self.lens,
            ..MosaicParams::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(frames: usize) -> RegistrationDoc {
        let h = Matrix3::new(1.0, 0.1, 5.0, -0.1, 1.0, 2.0, 0.0, 0.001, 1.0);
        RegistrationDoc {
            version: 1,
            reference: 0,
            frame_size: (64, 48),
            homographies: (0..frames).map(|_| Some(rows(&h))).collect(),
            lens: RadialDistortion::default(),
            tree_homographies: vec![None; frames],
            bounds: MosaicBounds {
                min: [-3.0, -4.0],
                max: [77.0, 56.0],
                offset: [3.0, 4.0],
                width: 80,
                height: 60,
            },
            edges: Vec::new(),
            parents: vec![None; frames],
            unlinked: Vec::new(),
            warnings: Vec::new(),
            bundle: None,
        }
    }

    #[test]
    fn a_version_1_document_is_written_without_a_version_and_reads_back_equal() {
        let d = doc(3);
        let text = serde_json::to_string(&d).expect("serialises");
        assert!(!text.contains("\"version\""), "{text}");
        assert_eq!(RegistrationDoc::from_json(&text).expect("reads"), d);
    }

    #[test]
    fn a_newer_version_or_a_foreign_document_is_refused() {
        let mut v = doc(2).to_json_value().expect("json");
        v["version"] = serde_json::json!(2);
        let e = RegistrationDoc::from_json(&v.to_string()).expect_err("newer");
        assert!(e.to_string().contains("version 2"), "{e}");
        let e = RegistrationDoc::from_json("{\"frames\": 3}").expect_err("foreign");
        assert!(
            e.to_string().starts_with("not a panorama.register output"),
            "{e}"
        );
    }

    #[test]
    fn a_document_without_a_lens_has_none() {
        let mut v = doc(2).to_json_value().expect("json");
        if let Some(o) = v.as_object_mut() {
            o.remove("lens");
        }
        let d = RegistrationDoc::from_json(&v.to_string()).expect("reads");
        assert!(d.lens.is_identity());
    }

    #[test]
    fn matrices_round_trip_the_rows() {
        let d = doc(2);
        let m = d.matrices();
        assert_eq!(m.len(), 2);
        let back = m[0].as_ref().map(rows);
        assert_eq!(back, d.homographies[0]);
        assert_eq!(m[0].map(|m| m[(0, 2)]), Some(5.0));
    }

    #[test]
    fn the_video_check_wants_one_homography_per_frame_and_two_registered() {
        let d = doc(3);
        assert!(d.check_video(3).is_ok());
        let e = d.check_video(4).expect_err("frame count");
        assert_eq!(
            e.to_string(),
            "the registration covers 3 frames but the video has 4"
        );
        let mut one = doc(3);
        one.homographies[1] = None;
        one.homographies[2] = None;
        assert!(one
            .check_video(3)
            .expect_err("one frame")
            .to_string()
            .contains("fewer than two"));
        let mut lens = doc(3);
        lens.lens = RadialDistortion::new(0.9, 0.0, 64, 48);
        assert!(lens.check_video(3).is_err());
    }
}
