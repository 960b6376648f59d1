//! Re-encoding a [`FrameSource`] with a new frame rate and size.
//!
//! Output frame `j` shows the source frame on screen at time `j / fps_out`
//! (index `floor(j * fps_in / fps_out)`), so lowering the rate drops frames
//! and raising it repeats them; the output lasts as long as the input
//! (`ceil(n * fps_out / fps_in)` frames).

use std::path::Path;

use super::limits::{check_frames, check_size};
use super::report::Reporter;
use super::resize::{resize_frame, target_size};
use super::{
    create_writer, FrameSource, MediaFormat, MediaLimits, OutputFormat, TranscodeParams, VideoInfo,
};
use crate::progress::checkpoint;
use crate::{CoreError, Frame, Progress};

pub(crate) fn run(
    src: &mut dyn FrameSource,
    dst: &Path,
    format: OutputFormat,
    params: &TranscodeParams,
    limits: &MediaLimits,
    progress: &dyn Progress,
) -> Result<VideoInfo, CoreError> {
    let info = src.info().clone();
    if info.frame_count == 0 {
        return Err(CoreError::NoFrames);
    }
    let fps_in = info.fps;
    let fps_out = params.fps.unwrap_or(fps_in);
    if !(fps_out.is_finite() && fps_out > 0.0 && fps_out <= 1000.0) {
        return Err(CoreError::invalid("fps", "a number in (0, 1000]", fps_out));
    }
    if params.width == Some(0) || params.height == Some(0) {
        return Err(CoreError::invalid("size", "positive width and height", "0"));
    }
    let (w, h) = target_size((info.width, info.height), params.width, params.height);
    check_size(w, h, limits)?;
    let out_count = output_count(info.frame_count, fps_in, fps_out);
    check_frames(out_count, limits)?;
    let mut sink = create_writer(dst, format, w, h, fps_out, limits)?;
    let mut cached: Option<(u64, Frame)> = None;
    let mut reporter = Reporter::new(progress, "transcode");
    for j in 0..out_count {
        checkpoint(progress)?;
        let idx = source_index(j, fps_in, fps_out, info.frame_count);
        let frame = match &cached {
            Some((i, f)) if *i == idx => f,
            _ => {
                let f = resize_frame(&src.frame(idx)?, w, h);
                &cached.insert((idx, f)).1
            }
        };
        sink.push(frame)?;
        reporter.report((j + 1) as f64 / out_count as f64, "encoding");
    }
    checkpoint(progress)?;
    sink.finish()?;
    reporter.done("done");
    Ok(format.written_info(w, h, out_count, fps_out))
}

/// The ffmpeg command that writes the video at `src` in `format` to its
/// standard output, for a response that streams a conversion without storing
/// it. None where ffmpeg cannot do it in one pass: sources it does not read
/// (ZIP, TAR, still images) and ZIP output (PNG frames). The container
/// choices stream: fragmented MP4 (no index to write at the end), Matroska
/// and Y4M as they are. Pictures keep the source's 4:2:0 planes (no RGB
/// round trip); FFV1 is lossless.
pub fn stream_command(
    src: &Path,
    format: OutputFormat,
    limits: &MediaLimits,
) -> Result<Option<std::process::Command>, CoreError> {
    use super::ffmpeg::{file_url, input_guard_args};
    if !matches!(super::sniff(src)?, MediaFormat::Ffmpeg | MediaFormat::Y4m) {
        return Ok(None);
    }
    let mut cmd = std::process::Command::new(&limits.ffmpeg);
    cmd.args(["-nostdin", "-v", "error"])
        .args(input_guard_args())
        .arg("-i")
        .arg(file_url(src)?)
        .args(["-map", "0:v:0", "-an", "-sn"]);
    match format {
        OutputFormat::Y4m => {
            cmd.args(["-pix_fmt", "yuv420p", "-f", "yuv4mpegpipe"]);
        }
        OutputFormat::Mkv => {
            cmd.args(["-c:v", "ffv1", "-level", "3", "-g", "1", "-f", "matroska"]);
        }
        OutputFormat::Mp4 => {
            cmd.args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
                .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "18"])
                .args(["-pix_fmt", "yuv420p"])
                .args(["-movflags", "frag_keyframe+empty_moov+default_base_moof"])
                .args(["-f", "mp4"]);
        }
        OutputFormat::Zip => return Ok(None),
    }
    cmd.arg("pipe:1");
    Ok(Some(cmd))
}

/// Frames needed to cover the input's duration at the new rate.
fn output_count(n: u64, fps_in: f64, fps_out: f64) -> u64 {
    ((n as f64 * fps_out / fps_in) - 1e-9).ceil().max(1.0) as u64
}

/// The source frame on screen at output frame `j`'s timestamp.
fn source_index(j: u64, fps_in: f64, fps_out: f64, n: u64) -> u64 {
    (((j as f64 * fps_in / fps_out) + 1e-9).floor() as u64).min(n - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_changes_drop_or_repeat_frames_by_timestamp() {
        let idx = |n, a, b| -> Vec<u64> {
            (0..output_count(n, a, b))
                .map(|j| source_index(j, a, b, n))
                .collect()
        };
        assert_eq!(idx(6, 30.0, 15.0), [0, 2, 4]);
        assert_eq!(idx(3, 10.0, 20.0), [0, 0, 1, 1, 2, 2]);
        assert_eq!(idx(5, 25.0, 25.0), [0, 1, 2, 3, 4]);
        assert_eq!(idx(10, 25.0, 30.0), [0, 0, 1, 2, 3, 4, 5, 5, 6, 7, 8, 9]);
        assert_eq!(output_count(1, 30.0, 1.0), 1);
    }
}
