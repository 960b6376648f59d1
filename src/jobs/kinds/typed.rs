//! The typed adapter every built-in kind goes through: its params are one
//! struct, parsed here (unknown fields rejected, `params.<path>` on a bad
//! value), checked by the kind against the probed inputs, normalised with
//! defaults filled in, and parsed again for the run. A kind only says what
//! its params are, how they are checked and what the run does.

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

use crate::error::ApiError;
use crate::jobs::{InputFile, InputSpec, JobContext, JobFailure, JobKind};
use crate::json_path::parse_params;

/// A job kind with typed params; every `TypedKind` is a [`JobKind`].
pub trait TypedKind: Send + Sync + 'static {
    /// The params the kind deserialises (unknown fields denied, defaults
    /// documented); its JSON Schema is what `GET /v1/kinds` and the OpenAPI
    /// document show.
    type Params: DeserializeOwned + Serialize + utoipa::ToSchema;

    /// The kind's name, e.g. `background.median`.
    fn name(&self) -> &'static str;
    /// One line for the docs.
    fn summary(&self) -> &'static str;
    fn inputs(&self) -> &'static [InputSpec];
    /// Names of the outputs a successful run stores (some are conditional).
    fn outputs(&self) -> &'static [&'static str];
    /// Check parsed params (calling the crate's `validate`, the only check
    /// of its bounds) and the probed inputs. Errors name the field as
    /// `params.x` / `inputs.x`.
    fn check(
        &self,
        params: &Self::Params,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<(), ApiError>;
    /// Run the job with its checked params.
    fn execute(&self, params: Self::Params, ctx: &mut JobContext) -> Result<(), JobFailure>;
    /// See [`JobKind::memory_estimate`]; `None` = the default estimate.
    fn memory_estimate(&self, _inputs: &BTreeMap<String, InputFile>) -> Option<u64> {
        None
    }
}

impl<T: TypedKind> JobKind for T {
    fn name(&self) -> &'static str {
        TypedKind::name(self)
    }
    fn summary(&self) -> &'static str {
        TypedKind::summary(self)
    }
    fn inputs(&self) -> &'static [InputSpec] {
        TypedKind::inputs(self)
    }
    fn outputs(&self) -> &'static [&'static str] {
        TypedKind::outputs(self)
    }
    fn params_schema(&self) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        <T::Params as utoipa::PartialSchema>::schema()
    }
    fn params_schemas(
        &self,
        out: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        <T::Params as utoipa::ToSchema>::schemas(out);
    }
    fn validate(
        &self,
        params: &Value,
        inputs: &BTreeMap<String, InputFile>,
    ) -> Result<Value, ApiError> {
        let p: T::Params = parse_params(params)?;
        self.check(&p, inputs)?;
        serde_json::to_value(p).map_err(ApiError::internal)
    }
    fn run(&self, ctx: &mut JobContext) -> Result<(), JobFailure> {
        let p: T::Params = ctx.params()?;
        self.execute(p, ctx)
    }
    fn memory_estimate(&self, _params: &Value, inputs: &BTreeMap<String, InputFile>) -> u64 {
        TypedKind::memory_estimate(self, inputs)
            .unwrap_or_else(|| crate::jobs::default_memory_estimate(inputs))
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use serde_json::{json, Value};
    use vsynth_core::video::VideoInfo;

    use crate::error::ApiError;
    use crate::jobs::{InputFile, Registry};

    fn video(width: u32, height: u32, frame_count: u64) -> InputFile {
        InputFile {
            asset_id: None,
            sha256: String::new(),
            media_type: "video/x-yuv4mpeg".into(),
            video: Some(VideoInfo {
                width,
                height,
                frame_count,
                fps: 25.0,
                container: "y4m".into(),
                codec: None,
            }),
            path: Default::default(),
            cache_dir: Default::default(),
            pin: None,
        }
    }

    /// The probed inputs a kind is checked against: a 64×48 video of 20
    /// frames under every video input name (pose: two photos and masks).
    fn inputs(kind: &str) -> BTreeMap<String, InputFile> {
        let names: &[&str] = match kind {
            "pose.synthesize" => &["photo1", "photo2", "mask1", "mask2"],
            "skeleton.import" => &["file"],
            _ => &["video"],
        };
        names
            .iter()
            .map(|n| (n.to_string(), video(64, 48, 20)))
            .collect()
    }

    fn field(kind: &str, params: Value) -> (u16, Option<String>) {
        let registry = Registry::builtin();
        let k = registry
            .get(kind)
            .unwrap_or_else(|| panic!("no kind {kind}"));
        match k.validate(&params, &inputs(kind)) {
            Ok(v) => panic!("{kind}: {params} was accepted as {v}"),
            Err(e @ ApiError::Validation { .. }) => {
                let status = e.status().as_u16();
                match e {
                    ApiError::Validation { field, .. } => (status, field),
                    _ => unreachable!(),
                }
            }
            Err(other) => panic!("{kind}: not a validation problem: {other:?}"),
        }
    }

    #[test]
    fn a_bad_value_of_every_kind_is_a_422_naming_its_exact_field() {
        let skeleton: Vec<[f32; 2]> = (0..21).map(|j| [10.0 + j as f32, 20.0]).collect();
        let table: Vec<(&str, Value, &str)> = vec![
            ("media.probe", json!({"bogus": 1}), "params.bogus"),
            ("media.transcode", json!({"format": "gif"}), "params.format"),
            (
                "media.transcode",
                json!({"format": "y4m", "width": 0}),
                "params.width",
            ),
            ("background.median", json!({"step": 0}), "params.step"),
            ("background.median", json!({"step": "two"}), "params.step"),
            ("skeleton.import", json!({"format": "xyz"}), "params.format"),
            (
                "sprites.track",
                json!({"initial": skeleton, "options": {"bogus": 1}}),
                "params.options.bogus",
            ),
            (
                "sprites.animate",
                json!({"options": {"bogus": true}}),
                "params.options.bogus",
            ),
            (
                "sprites.animate",
                json!({"synthesize_above": -1.0, "source_skeletons": null}),
                "params.source_skeletons",
            ),
            (
                "pose.synthesize",
                json!({"skeletons": [skeleton, skeleton], "target": skeleton, "alpha": "x"}),
                "params.alpha",
            ),
            (
                "pose.synthesize",
                json!({"skeletons": [skeleton], "target": skeleton}),
                "params.skeletons",
            ),
            (
                "panorama.register",
                json!({"preview_width": 10}),
                "params.preview_width",
            ),
            (
                "panorama.register",
                json!({"radial_distortion": 3}),
                "params.radial_distortion",
            ),
            (
                "panorama.background",
                json!({"patch_size": 2}),
                "params.patch_size",
            ),
            (
                "panorama.segment",
                json!({"confidence": 1.5}),
                "params.confidence",
            ),
            (
                "panorama.segment",
                json!({"background": {"projection": "spherical"}}),
                "params.background.projection",
            ),
            ("panorama.augment", json!({"zoom": 30.0}), "params.zoom"),
            (
                "panorama.augment",
                json!({"keyframes": [{"frame": 25, "pan_deg": 0.0, "tilt_deg": 0.0, "roll_deg": 0.0}]}),
                "params.keyframes[0]",
            ),
            (
                "panorama.augment",
                json!({"motion_blur": 2.0}),
                "params.motion_blur",
            ),
            (
                "panorama.augment",
                json!({"output_width": 9000}),
                "params.output_width",
            ),
            (
                "traffic.propose",
                json!({"open_radius": 1000000}),
                "params.open_radius",
            ),
            (
                "traffic.analyze",
                json!({"vehicles": [], "options": {"components": 0}}),
                "params.options.components",
            ),
            (
                "traffic.analyze",
                json!({"vehicles": []}),
                "params.vehicles",
            ),
            (
                "traffic.synthesize",
                json!({"preset": "rush"}),
                "params.preset",
            ),
            (
                "traffic.synthesize",
                json!({"preset": "normal", "preset_options": {"duration_s": -1.0}}),
                "params.preset_options.duration_s",
            ),
        ];
        let registry = Registry::builtin();
        for name in registry.names() {
            assert!(
                table.iter().any(|(k, ..)| *k == name),
                "the table has no bad value for {name}"
            );
        }
        for (kind, params, expected) in table {
            assert_eq!(
                field(kind, params.clone()),
                (422, Some(expected.to_string())),
                "{kind} with {params}"
            );
        }
    }

    #[test]
    fn normalised_params_are_the_defaults_and_parse_again() {
        // The normalised params a kind stores are what it parses at run time.
        let registry = Registry::builtin();
        let k = registry.get("panorama.augment").unwrap();
        let v = k
            .validate(&Value::Null, &inputs("panorama.augment"))
            .unwrap();
        assert_eq!(v["zoom"], json!(0.8));
        assert_eq!(k.validate(&v, &inputs("panorama.augment")).unwrap(), v);
        let k = registry.get("background.median").unwrap();
        assert_eq!(
            k.validate(&json!({}), &inputs("background.median"))
                .unwrap(),
            json!({"step": 1, "max_frames": null})
        );
    }
}
