//! Glue between uploads and the core media readers: classify a media type,
//! probe a finished upload, and turn it into an asset without losing anything.

use std::path::{Path, PathBuf};

use vsynth_core::video::{self, MediaLimits, VideoInfo};
use vsynth_core::CoreError;

use crate::db::assets::{self, AssetRow, NewAsset};
use crate::error::ApiError;
use crate::source_pool::PooledSource;
use crate::state::AppState;

/// How an upload with a given Content-Type is treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UploadClass {
    /// Something with frames; probed at upload.
    Media,
    /// A JSON document; must parse.
    Json,
    /// A text document (BVH, ASF/AMC motion capture, CSV, CVAT XML).
    Text,
}

/// Media types accepted for upload.
pub const ACCEPTED: &str = "video/*, image/png, image/jpeg, application/zip, application/x-tar, application/octet-stream, application/json, text/plain, application/xml";

pub fn classify(content_type: &str) -> Result<(UploadClass, String), ApiError> {
    let essence = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    let class = match essence.as_str() {
        e if e.starts_with("video/") => UploadClass::Media,
        "image/png"
        | "image/jpeg"
        | "application/zip"
        | "application/x-zip-compressed"
        | "application/x-tar"
        | "application/octet-stream"
        | "application/x-yuv4mpeg" => UploadClass::Media,
        "application/json" => UploadClass::Json,
        "text/plain" | "application/x-bvh" | "text/x-bvh" | "text/csv" | "application/xml"
        | "text/xml" => UploadClass::Text,
        "" => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "a Content-Type header is required; accepted: {ACCEPTED}"
            )))
        }
        other => {
            return Err(ApiError::UnsupportedMediaType(format!(
                "Content-Type `{other}` is not accepted; accepted: {ACCEPTED}"
            )))
        }
    };
    Ok((class, essence))
}

/// Map a core media error to the problem a client sees.
pub fn media_problem(e: CoreError) -> ApiError {
    match e {
        CoreError::FfmpegMissing => ApiError::DependencyMissing(e.to_string()),
        CoreError::Io(io) => ApiError::from(io),
        CoreError::LimitExceeded { .. } => ApiError::UnprocessableMedia(e.to_string()),
        CoreError::FrameOutOfRange { .. } => ApiError::NotFound(e.to_string()),
        CoreError::InvalidInput { field, .. } => ApiError::validation(field, "invalid media"),
        other => ApiError::UnprocessableMedia(other.to_string()),
    }
}

/// What probing an upload found: the video's metadata and, for decoded
/// video, its frame index (stored in the blob's cache folder after ingest).
type Probed = (Option<VideoInfo>, Option<video::FrameIndex>);

fn probe_blocking(
    path: &Path,
    class: UploadClass,
    limits: &MediaLimits,
) -> Result<Probed, ApiError> {
    match class {
        UploadClass::Media => video::probe_indexed(path, limits, &vsynth_core::NoProgress)
            .map(|(info, index)| (Some(info), index))
            .map_err(media_problem),
        UploadClass::Json => {
            let f = std::fs::File::open(path)?;
            // Parse without building a value. `Shallow` recurses through
            // `deserialize_any`, so serde_json's recursion limit (128) refuses
            // documents nested deeper than any job could read (`IgnoredAny`
            // would skip them iteratively and store them).
            let mut de = serde_json::Deserializer::from_reader(std::io::BufReader::new(f));
            <Shallow as serde::Deserialize>::deserialize(&mut de)
                .and_then(|_| de.end())
                .map_err(|e| {
                    ApiError::validation("body", format!("the body is not valid JSON: {e}"))
                })?;
            Ok((None, None))
        }
        UploadClass::Text => {
            let bytes = std::fs::read(path)?;
            std::str::from_utf8(&bytes)
                .map_err(|_| ApiError::validation("body", "a text upload must be UTF-8"))?;
            Ok((None, None))
        }
    }
}

/// A JSON value checked for well-formedness and depth, and then dropped.
struct Shallow;

impl<'de> serde::Deserialize<'de> for Shallow {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Shallow;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("any JSON value")
            }
            fn visit_bool<E>(self, _: bool) -> Result<Shallow, E> {
                Ok(Shallow)
            }
            fn visit_i64<E>(self, _: i64) -> Result<Shallow, E> {
                Ok(Shallow)
            }
            fn visit_u64<E>(self, _: u64) -> Result<Shallow, E> {
                Ok(Shallow)
            }
            fn visit_f64<E>(self, _: f64) -> Result<Shallow, E> {
                Ok(Shallow)
            }
            fn visit_str<E>(self, _: &str) -> Result<Shallow, E> {
                Ok(Shallow)
            }
            fn visit_unit<E>(self) -> Result<Shallow, E> {
                Ok(Shallow)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Shallow, A::Error> {
                while a.next_element::<Shallow>()?.is_some() {}
                Ok(Shallow)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Shallow, A::Error> {
                while a.next_entry::<serde::de::IgnoredAny, Shallow>()?.is_some() {}
                Ok(Shallow)
            }
        }
        d.deserialize_any(V)
    }
}

/// Probe a finished temporary file and store it as an asset. On any failure the
/// temporary file is removed and nothing else changes.
pub async fn ingest_asset(
    state: &AppState,
    tenant_id: &str,
    tmp: PathBuf,
    sha: Option<String>,
    class: UploadClass,
    media_type: &str,
    filename: Option<&str>,
) -> Result<AssetRow, ApiError> {
    let limits = state.settings.media.clone();
    let blobs = state.blobs.clone();
    let tmp2 = tmp.clone();
    let result = tokio::task::spawn_blocking(
        move || -> Result<(String, u64, Option<VideoInfo>, Vec<String>), ApiError> {
            let (video, index) = probe_blocking(&tmp2, class, &limits)?;
            let (sha, bytes) = match sha {
                Some(s) => {
                    let bytes = std::fs::metadata(&tmp2)?.len();
                    blobs.ingest(&tmp2, &s)?;
                    (s, bytes)
                }
                None => blobs.ingest_file(&tmp2)?,
            };
            let warnings = index.as_ref().map(|i| i.warnings()).unwrap_or_default();
            if let Some(index) = index {
                // Derived data: a failure here only costs a later re-index.
                if let Err(e) = index.save(&blobs.cache_dir(&sha)) {
                    tracing::warn!(sha = %sha, error = %e, "could not store the frame index");
                }
                blobs.derived_changed(&sha);
            }
            Ok((sha, bytes, video, warnings))
        },
    )
    .await
    .map_err(ApiError::internal)?;
    let (sha, bytes, video, warnings) = match result {
        Ok(v) => v,
        Err(e) => {
            let _ = tokio::fs::remove_file(&tmp).await;
            return Err(e);
        }
    };
    // The blob reaches the shared store before the row naming it exists.
    state.blobs.share(&sha).await?;
    let kind = if video.is_some() { "video" } else { "document" };
    let row = assets::insert(
        &state.db,
        NewAsset {
            tenant_id,
            sha256: &sha,
            bytes,
            media_type,
            filename,
            kind,
            video: video.as_ref(),
            warnings: &warnings,
        },
    )
    .await?;
    Ok(row)
}

/// Decode frame `n` of a stored blob and encode it as PNG. The decoder is
/// kept open for the next request of the same blob ([`crate::source_pool`]).
pub async fn frame_png(state: &AppState, sha: &str, n: u64) -> Result<Vec<u8>, ApiError> {
    let pooled = state.sources.take(sha);
    let path = match pooled {
        Some(_) => None,
        None => Some(state.blobs.fetch(sha).await?),
    };
    let cache = state.blobs.cache_dir(sha);
    let limits = state.settings.media.clone();
    let pool = state.sources.clone();
    let sha = sha.to_string();
    tokio::task::spawn_blocking(move || -> Result<Vec<u8>, ApiError> {
        let mut item = match (pooled, path) {
            (Some(p), _) => p,
            (None, Some(fetched)) => {
                let source = video::open(&fetched, &limits, &cache).map_err(media_problem)?;
                PooledSource {
                    source,
                    path: fetched.path().to_path_buf(),
                }
            }
            (None, None) => return Err(ApiError::internal("no source for the frame")),
        };
        let count = item.source.info().frame_count;
        if n >= count {
            pool.put(&sha, item);
            return Err(ApiError::NotFound(format!(
                "frame {n} (the video has {count} frames)"
            )));
        }
        // A source that failed is not put back: its decoder state is unknown.
        let frame = item.source.frame(n).map_err(media_problem)?;
        pool.put(&sha, item);
        png_fast(&frame)
    })
    .await
    .map_err(ApiError::internal)?
}

/// PNG with fast compression: a 1080p frame in tens of milliseconds, not
/// hundreds (the bytes are a little larger; the pixels are the same).
pub fn png_fast(frame: &vsynth_core::Frame) -> Result<Vec<u8>, ApiError> {
    let mut out = Vec::new();
    vsynth_core::png::encode_fast_into(frame, &mut out).map_err(ApiError::internal)?;
    Ok(out)
}
