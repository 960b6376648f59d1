//! Importers that turn motion capture and 2D keypoints into [`crate::skeleton`]
//! sequences on the 21-joint topology (thesis §3.3.1: "a conversion script
//! was written to transform the skeleton data from the CMU database").
//!
//! * [`bvh`] — BVH of any rig (CMU, Mixamo, mocapbank, ...).
//! * [`asf`] — CMU ASF skeleton + AMC motion.
//! * [`mocap`] — forward kinematics output, camera projection and the mapping
//!   of mocap joint names onto the 21 joints.
//! * [`keypoints`] — COCO-17 and OpenPose BODY_25 keypoint JSON.

pub mod asf;
pub mod bvh;
pub mod keypoints;
pub mod mocap;

pub use mocap::{Camera, Motion3d};

use crate::skeleton::SkeletonSequence;
use crate::SpritesError;

/// The formats [`import`] understands.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkeletonFormat {
    /// Native skeleton-sequence JSON.
    Json,
    Bvh,
    /// CMU AMC motion; needs the ASF skeleton text too.
    Amc,
    Coco17,
    Openpose25,
}

/// Inputs of [`import`]: the file text (and the ASF text for AMC).
#[derive(Debug, Clone, Default)]
pub struct ImportInput<'a> {
    pub text: &'a str,
    /// ASF skeleton text, required for [`SkeletonFormat::Amc`].
    pub asf: Option<&'a str>,
}

/// Parameters of [`import`] (JSON with every field optional).
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImportParams {
    /// Projection for 3D mocap (BVH, ASF/AMC).
    #[cfg_attr(feature = "schema", schema(default))]
    pub camera: Camera,
    /// Frame rate for keypoint formats that carry none.
    pub fps: f64,
    /// Keypoints with lower confidence become `None`.
    pub min_confidence: f32,
}

impl Default for ImportParams {
    fn default() -> Self {
        Self {
            camera: Camera::default(),
            fps: 30.0,
            min_confidence: 0.05,
        }
    }
}

/// Import any supported format into a validated 21-joint sequence (or the
/// file's own topology for native JSON).
pub fn import(
    format: SkeletonFormat,
    input: &ImportInput<'_>,
    params: &ImportParams,
) -> Result<SkeletonSequence, SpritesError> {
    let seq = match format {
        SkeletonFormat::Json => SkeletonSequence::from_json(input.text)?,
        SkeletonFormat::Bvh => bvh::parse(input.text)?.to_human21(&params.camera)?,
        SkeletonFormat::Amc => {
            let asf_text = input.asf.ok_or_else(|| {
                SpritesError::invalid("asf", "the ASF skeleton text for an AMC file", "none")
            })?;
            let skel = asf::parse_asf(asf_text)?;
            asf::parse_amc(&skel, input.text)?.to_human21(&params.camera)?
        }
        SkeletonFormat::Coco17 => {
            keypoints::import_coco17(input.text, params.fps, params.min_confidence)?
        }
        SkeletonFormat::Openpose25 => {
            keypoints::import_openpose25(input.text, params.fps, params.min_confidence)?
        }
    };
    seq.validate(None)?;
    Ok(seq)
}

/// The shared sample data folder (`../shared/data` next to the repository,
/// falling back to `/work/shared/data`), when present.
pub fn shared_data_dir() -> Option<std::path::PathBuf> {
    let rel = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    [rel, std::path::PathBuf::from("/work/shared/data")]
        .into_iter()
        .find(|p| p.is_dir())
}
