//! `/v1/jobs/{id}/outputs/...`: job outputs with Range and ETag support;
//! video outputs also as single PNG frames and converted (per request, not
//! stored) to MP4, FFV1 Matroska, Y4M or a ZIP of PNGs.

use axum::extract::State;
use axum::http::HeaderMap;
use axum::response::Response;
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::{router::OpenApiRouter, routes};
use vsynth_core::video::{self, OutputFormat, TranscodeParams};
use vsynth_core::NoProgress;

use crate::db::jobs::{self as jobdb, OutputRow};
use crate::error::{ApiError, ApiResult, Problem};
use crate::extract::{ApiPath, ApiQuery, Tenant};
use crate::media::media_problem;
use crate::state::AppState;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(get_output))
        .routes(routes!(get_output_frame))
}

async fn load(state: &AppState, tenant: &Tenant, id: &str, name: &str) -> ApiResult<OutputRow> {
    jobdb::get(&state.db, &tenant.tenant_id, id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id}")))?;
    jobdb::output(&state.db, id, name)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("output `{name}` of job {id}")))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct OutputQuery {
    /// For video outputs: `mp4` (H.264), `mkv` (FFV1, lossless), `y4m` or `zip`
    /// (PNG frames). Default: as stored. Another format than the stored one is
    /// transcoded for this response and not kept.
    #[param(value_type = Option<String>)]
    pub format: Option<OutputFormat>,
}

/// Download an output. Supports `Range` (206) and `ETag`/`If-None-Match` (304).
#[utoipa::path(get, path = "/v1/jobs/{id}/outputs/{name}", tag = "outputs",
    params(("id" = String, Path), ("name" = String, Path), OutputQuery, ("Range" = Option<String>, Header)),
    responses((status = 200, description = "The output bytes"), (status = 206, description = "Partial content"),
        (status = 304, description = "Unchanged"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 416, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_output(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath((id, name)): ApiPath<(String, String)>,
    ApiQuery(q): ApiQuery<OutputQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let out = load(&state, &tenant, &id, &name).await?;
    let Some(format) = q.format else {
        let etag = format!("\"{}\"", out.sha256);
        // A range of an object not cached here is a ranged GET on the shared store.
        if let Some(len) = state.blobs.remote_only_len(&out.sha256).await? {
            if let Some(resp) = crate::serve_file::serve_remote_range(
                &state.blobs,
                &out.sha256,
                len,
                &out.media_type,
                &etag,
                &headers,
            )
            .await?
            {
                return Ok(resp);
            }
        }
        return serve_stored(&state, &out, &headers).await;
    };
    if out.video.is_none() {
        return Err(ApiError::validation(
            "format",
            format!("output `{name}` is not a video"),
        ));
    }
    if out.media_type == format.media_type() {
        // Already stored in that format.
        return serve_stored(&state, &out, &headers).await;
    }
    let ext = format.extension();
    let src_path = state.blobs.fetch(&out.sha256).await?;
    // Another format is a conversion for this response only, never stored:
    // streamed from ffmpeg's output as it is produced where ffmpeg reads the
    // stored file and can write the format to a pipe (MP4/MKV/Y4M both ways);
    // otherwise (PNG frames in a ZIP) written to a temporary file that is
    // served from its open handle and unlinked.
    if let Some(cmd) =
        video::stream_command(&src_path, format, &state.settings.media).map_err(media_problem)?
    {
        return stream_conversion(cmd, src_path, format, &format!("{name}.{ext}"));
    }
    let cache = state.blobs.cache_dir(&out.sha256);
    let tmp = state.blobs.temp_path(&format!("derived.{ext}"));
    let limits = state.settings.media.clone();
    let tmp2 = tmp.clone();
    tokio::task::spawn_blocking(move || -> ApiResult<()> {
        let mut src = video::open(&src_path, &limits, &cache).map_err(media_problem)?;
        video::transcode(
            src.as_mut(),
            &tmp2,
            format,
            &TranscodeParams::default(),
            &limits,
            &NoProgress,
        )
        .map(|_| ())
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp2);
            media_problem(e)
        })
    })
    .await
    .map_err(ApiError::internal)??;
    let etag = format!("\"{}.{ext}\"", out.sha256);
    let file_name = format!("{name}.{ext}");
    let served =
        crate::serve_file::serve(&tmp, format.media_type(), &etag, &headers, Some(&file_name))
            .await;
    // The response holds the open file; the name goes now.
    let _ = tokio::fs::remove_file(&tmp).await;
    served
}

/// The output's stored bytes (Range, ETag), fetched into this machine's cache.
async fn serve_stored(
    state: &AppState,
    out: &OutputRow,
    headers: &HeaderMap,
) -> ApiResult<Response> {
    let path = state.blobs.fetch(&out.sha256).await?;
    crate::serve_file::serve(
        &path,
        &out.media_type,
        &format!("\"{}\"", out.sha256),
        headers,
        None,
    )
    .await
}

/// Frame `n` (0-based) of a video or image output as PNG.
#[utoipa::path(get, path = "/v1/jobs/{id}/outputs/{name}/frames/{n}", tag = "outputs",
    params(("id" = String, Path), ("name" = String, Path), ("n" = u64, Path)),
    responses((status = 200, body = crate::routes::assets::FileBytes, content_type = "image/png", description = "The frame"),
        (status = 404, body = Problem, content_type = "application/problem+json")),
    security(("bearer" = [])))]
async fn get_output_frame(
    State(state): State<AppState>,
    tenant: Tenant,
    ApiPath((id, name, n)): ApiPath<(String, String, u64)>,
) -> ApiResult<Response> {
    let out = load(&state, &tenant, &id, &name).await?;
    if out.video.is_none() {
        return Err(ApiError::NotFound(format!(
            "frames of output `{name}` (it is not a video)"
        )));
    }
    let png = crate::media::frame_png(&state, &out.sha256, n).await?;
    super::assets::png_response(png, &format!("\"{}.{n}\"", out.sha256))
}

/// The response body is ffmpeg's standard output, chunk by chunk (no
/// `Content-Length`, no ranges: the size is not known before the end). The
/// child is killed when the client goes away (the body is dropped); the
/// source stays pinned until the stream ends.
fn stream_conversion(
    cmd: std::process::Command,
    source: crate::storage::Fetched,
    format: OutputFormat,
    file_name: &str,
) -> ApiResult<Response> {
    let mut cmd = tokio::process::Command::from(cmd);
    cmd.stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .kill_on_drop(true);
    let mut child = cmd.spawn().map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => {
            ApiError::DependencyMissing("ffmpeg is not installed".into())
        }
        _ => ApiError::internal(e),
    })?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| ApiError::internal("ffmpeg has no stdout"))?;
    let stream = tokio_util::io::ReaderStream::with_capacity(stdout, 256 << 10);
    // The child and the pinned source live as long as the body.
    let held = std::sync::Arc::new(std::sync::Mutex::new(Some((child, source))));
    let body = futures_util::StreamExt::chain(
        stream,
        futures_util::stream::once(async move {
            let taken = held.lock().ok().and_then(|mut g| g.take());
            if let Some((mut child, _source)) = taken {
                match child.wait().await {
                    Ok(st) if st.success() => {}
                    // Failing the body tells the client the file is cut short.
                    _ => return Err(std::io::Error::other("the conversion failed")),
                }
            }
            Ok(bytes::Bytes::new())
        }),
    );
    Response::builder()
        .header(axum::http::header::CONTENT_TYPE, format.media_type())
        .header(
            axum::http::header::CONTENT_DISPOSITION,
            format!("attachment; filename=\"{file_name}\""),
        )
        .header(axum::http::header::CACHE_CONTROL, "no-store")
        .body(axum::body::Body::from_stream(body))
        .map_err(ApiError::internal)
}
