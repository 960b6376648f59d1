//! End-to-end tests of the public video API on files made here.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::*;
use crate::NoProgress;

/// A moving gradient clip: every frame differs and every channel varies.
pub(crate) fn clip(n: usize, w: u32, h: u32) -> Vec<Frame> {
    (0..n)
        .map(|i| {
            Frame::from_fn(w, h, |x, y| {
                let t = i as u32 * 7;
                image::Rgb([
                    ((x * 255 / w.max(1)) + t) as u8,
                    ((y * 255 / h.max(1)) + 2 * t) as u8,
                    (((x + y) * 3) ^ t) as u8,
                ])
            })
        })
        .collect()
}

fn write_all(path: &Path, format: OutputFormat, frames: &[Frame], fps: f64) {
    let (w, h) = frames[0].dimensions();
    let mut sink = create_writer(path, format, w, h, fps, &MediaLimits::default()).unwrap();
    for f in frames {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
}

fn read_all(path: &Path) -> Vec<Frame> {
    let mut src = open(path, &MediaLimits::default(), &path.with_extension("cache")).unwrap();
    (0..src.info().frame_count)
        .map(|i| src.frame(i).unwrap())
        .collect()
}

fn max_diff(a: &Frame, b: &Frame) -> u8 {
    a.as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

fn png_bytes(f: &Frame) -> Vec<u8> {
    let mut v = Vec::new();
    f.write_to(&mut std::io::Cursor::new(&mut v), image::ImageFormat::Png)
        .unwrap();
    v
}

/// A ZIP holding the given (name, bytes) entries.
fn make_zip(path: &Path, entries: &[(&str, Vec<u8>)]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, bytes) in entries {
        z.start_file(*name, zip::write::SimpleFileOptions::default())
            .unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

/// The first bytes of a PNG declaring `w`×`h` (valid signature, IHDR and CRC; no pixel data).
fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
    v.extend_from_slice(&13u32.to_be_bytes());
    v.extend_from_slice(&ihdr);
    v.extend_from_slice(&crc32(&ihdr).to_be_bytes());
    // A tiny IDAT that would inflate to nothing useful: the reader must stop before it.
    v.extend_from_slice(&[0, 0, 0, 0]);
    v.extend_from_slice(b"IDAT");
    v.extend_from_slice(&crc32(b"IDAT").to_be_bytes());
    v
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn p(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

#[test]
fn y4m_444_round_trip_is_within_two_levels_and_exact_on_re_encode() {
    let d = tmp();
    let frames = clip(4, 21, 13);
    let path = p(&d, "a.y4m");
    let lim = MediaLimits::default();
    let mut sink = create_y4m_writer(&path, 21, 13, 30.0, Y4mChroma::C444, &lim).unwrap();
    for f in &frames {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
    let back = read_all(&path);
    assert_eq!(back.len(), 4);
    for (a, b) in frames.iter().zip(&back) {
        assert!(max_diff(a, b) <= 2, "diff {}", max_diff(a, b));
    }
    // Frames that came from Y4M are representable, so a second generation is lossless.
    let path2 = p(&d, "b.y4m");
    let mut sink = create_y4m_writer(&path2, 21, 13, 30.0, Y4mChroma::C444, &lim).unwrap();
    for f in &back {
        sink.push(f).unwrap();
    }
    sink.finish().unwrap();
    assert_eq!(read_all(&path2), back);
    let info = probe(&path, &lim).unwrap();
    assert_eq!(
        (info.width, info.height, info.frame_count, info.fps),
        (21, 13, 4, 30.0)
    );
    assert_eq!(info.container, "y4m");
}

#[test]
fn y4m_420_round_trip_keeps_luma_detail_and_smooth_colour() {
    let d = tmp();
    // Smooth colours so 2x2 chroma averaging loses little; odd size exercises edge blocks.
    let frames: Vec<Frame> = (0..3)
        .map(|i| {
            Frame::from_fn(33, 17, |x, y| {
                image::Rgb([(x * 6 + i) as u8, (y * 12) as u8, 128])
            })
        })
        .collect();
    let path = p(&d, "a.y4m");
    write_all(&path, OutputFormat::Y4m, &frames, 29.97);
    let head = std::fs::read(&path).unwrap();
    assert!(head.starts_with(b"YUV4MPEG2 W33 H17 F30000:1001 Ip A1:1 C420jpeg\n"));
    let back = read_all(&path);
    for (a, b) in frames.iter().zip(&back) {
        assert!(max_diff(a, b) <= 12, "diff {}", max_diff(a, b));
    }
}

#[test]
fn y4m_random_access_equals_sequential_decode() {
    let d = tmp();
    let path = p(&d, "a.y4m");
    write_all(&path, OutputFormat::Y4m, &clip(9, 16, 8), 25.0);
    let seq = read_all(&path);
    let mut src = open(&path, &MediaLimits::default(), d.path()).unwrap();
    for i in [8, 0, 5, 3, 3, 7] {
        assert_eq!(src.frame(i).unwrap(), seq[i as usize]);
    }
    assert!(matches!(
        src.frame(9),
        Err(CoreError::FrameOutOfRange { index: 9, count: 9 })
    ));
}

#[test]
fn y4m_with_frame_parameters_is_indexed_by_scanning() {
    let d = tmp();
    let path = p(&d, "v.y4m");
    let mut bytes = b"YUV4MPEG2 W2 H2 F25:1 Cmono\n".to_vec();
    for (i, hdr) in [&b"FRAME\n"[..], b"FRAME Ixx\n", b"FRAME\n"]
        .iter()
        .enumerate()
    {
        bytes.extend_from_slice(hdr);
        bytes.extend_from_slice(&[16 + 50 * i as u8; 4]);
    }
    std::fs::write(&path, bytes).unwrap();
    let mut src = open(&path, &MediaLimits::default(), d.path()).unwrap();
    assert_eq!(src.info().frame_count, 3);
    let levels: Vec<u8> = (0..3).map(|i| src.frame(i).unwrap().as_raw()[0]).collect();
    assert_eq!(levels, [0, 58, 116]);
}

#[test]
fn truncated_y4m_is_corrupt_and_header_only_has_no_frames() {
    let d = tmp();
    let path = p(&d, "a.y4m");
    write_all(&path, OutputFormat::Y4m, &clip(3, 16, 8), 25.0);
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.truncate(bytes.len() - 10);
    std::fs::write(&path, &bytes).unwrap();
    let err = probe(&path, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("truncated")),
        "{err}"
    );
    std::fs::write(&path, b"YUV4MPEG2 W16 H8 F25:1\n").unwrap();
    assert!(matches!(
        probe(&path, &MediaLimits::default()),
        Err(CoreError::NoFrames)
    ));
}

#[test]
fn y4m_headers_beyond_limits_or_overflowing_or_exotic_are_rejected() {
    let d = tmp();
    let path = p(&d, "a.y4m");
    let lim = MediaLimits::default();
    std::fs::write(
        &path,
        b"YUV4MPEG2 W4294967295 H4294967295 F25:1 C444\nFRAME\n",
    )
    .unwrap();
    assert!(matches!(
        probe(&path, &lim),
        Err(CoreError::LimitExceeded { .. })
    ));
    let huge = MediaLimits {
        max_width: u32::MAX,
        max_height: u32::MAX,
        ..MediaLimits::default()
    };
    // 4294967295² * 3 overflows nothing in u64 but cannot be a real file: truncated.
    assert!(matches!(probe(&path, &huge), Err(CoreError::Corrupt(_))));
    std::fs::write(&path, b"YUV4MPEG2 W4 H4 F25:1 C420p10\nFRAME\n").unwrap();
    assert!(matches!(probe(&path, &lim), Err(CoreError::Unsupported(_))));
    std::fs::write(&path, b"YUV4MPEG2 W4 H4 F25:0\nFRAME\n").unwrap();
    assert!(matches!(probe(&path, &lim), Err(CoreError::Corrupt(_))));
    // Multi-byte UTF-8 in a parameter is ignored like any unknown tag.
    let mut utf = "YUV4MPEG2 W1 H1 \u{e9}x Cmono\nFRAME\n".as_bytes().to_vec();
    utf.push(0x80);
    std::fs::write(&path, &utf).unwrap();
    assert_eq!(probe(&path, &lim).unwrap().frame_count, 1);
    std::fs::write(&path, b"YUV4MPEG2 W4 H4 F25:0\nFRAME\n").unwrap();
    assert!(matches!(probe(&path, &lim), Err(CoreError::Corrupt(_))));
    let mut many = b"YUV4MPEG2 W1 H1 F25:1 Cmono\n".to_vec();
    for _ in 0..11 {
        many.extend_from_slice(b"FRAME\n\x80");
    }
    std::fs::write(&path, &many).unwrap();
    let few = MediaLimits {
        max_frames: 10,
        ..MediaLimits::default()
    };
    assert!(matches!(
        probe(&path, &few),
        Err(CoreError::LimitExceeded { got: 11, .. })
    ));
    assert_eq!(probe(&path, &lim).unwrap().frame_count, 11);
}

#[test]
fn zip_round_trip_is_exact_and_random_access_matches() {
    let d = tmp();
    let frames = clip(5, 19, 11);
    let path = p(&d, "a.zip");
    write_all(&path, OutputFormat::Zip, &frames, 25.0);
    assert_eq!(read_all(&path), frames);
    let info = probe(&path, &MediaLimits::default()).unwrap();
    assert_eq!((info.width, info.height, info.frame_count), (19, 11, 5));
    assert_eq!(info.container, "zip");
    let mut src = open(&path, &MediaLimits::default(), d.path()).unwrap();
    assert_eq!(src.frame(3).unwrap(), frames[3]);
    assert_eq!(src.frame(1).unwrap(), frames[1]);
}

#[test]
fn zip_frames_are_naturally_ordered_and_metadata_is_skipped() {
    let d = tmp();
    let frames = clip(3, 8, 8);
    let path = p(&d, "a.zip");
    make_zip(
        &path,
        &[
            ("seq/f10.png", png_bytes(&frames[2])),
            ("seq/f2.png", png_bytes(&frames[1])),
            ("__MACOSX/seq/._f1.png", b"junk".to_vec()),
            ("seq/.f0.png", b"junk".to_vec()),
            ("seq/notes.txt", b"hello".to_vec()),
            ("seq/f1.png", png_bytes(&frames[0])),
        ],
    );
    assert_eq!(read_all(&path), frames);
}

#[test]
fn zip_with_a_parent_directory_entry_is_rejected() {
    let d = tmp();
    let path = p(&d, "a.zip");
    let f = png_bytes(&clip(1, 4, 4)[0]);
    make_zip(&path, &[("000.png", f.clone()), ("../x.png", f)]);
    let err = probe(&path, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("../x.png")),
        "{err}"
    );
}

#[test]
fn a_png_declaring_100000_squared_pixels_is_refused_before_decoding() {
    let d = tmp();
    let bomb = png_header_only(100_000, 100_000);
    let path = p(&d, "bomb.png");
    std::fs::write(&path, &bomb).unwrap();
    let lim = MediaLimits::default();
    assert!(matches!(
        probe(&path, &lim),
        Err(CoreError::LimitExceeded { got: 100_000, .. })
    ));
    let zpath = p(&d, "bomb.zip");
    make_zip(&zpath, &[("0001.png", bomb)]);
    let err = probe(&zpath, &lim).unwrap_err();
    assert!(
        matches!(&err, CoreError::LimitExceeded { what, .. } if what.contains("0001.png")),
        "{err}"
    );
    // Even with generous limits the header-only file fails as corrupt, not by allocating.
    let big = MediaLimits {
        max_width: 200_000,
        max_height: 200_000,
        ..MediaLimits::default()
    };
    let mut src = open(&path, &big, d.path()).unwrap();
    assert!(src.frame(0).is_err());
}

#[test]
fn mixed_frame_sizes_name_the_offending_entry() {
    let d = tmp();
    let path = p(&d, "a.zip");
    make_zip(
        &path,
        &[
            ("1.png", png_bytes(&clip(1, 8, 8)[0])),
            ("2.png", png_bytes(&clip(1, 9, 8)[0])),
        ],
    );
    let err = probe(&path, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("`2.png` is 9x8")),
        "{err}"
    );
}

#[test]
fn archives_without_frames_report_no_frames() {
    let d = tmp();
    let path = p(&d, "a.zip");
    make_zip(&path, &[("readme.txt", b"x".to_vec())]);
    assert!(matches!(
        probe(&path, &MediaLimits::default()),
        Err(CoreError::NoFrames)
    ));
    make_zip(&path, &[]);
    assert_eq!(sniff(&path).unwrap(), MediaFormat::Zip);
    assert!(matches!(
        probe(&path, &MediaLimits::default()),
        Err(CoreError::NoFrames)
    ));
}

#[test]
fn a_non_image_inside_a_png_name_is_corrupt_with_its_name() {
    let d = tmp();
    let path = p(&d, "a.zip");
    make_zip(&path, &[("1.png", b"this is text".to_vec())]);
    let err = probe(&path, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("1.png")),
        "{err}"
    );
}

#[test]
fn single_png_and_jpeg_are_one_frame_videos() {
    let d = tmp();
    let f = clip(1, 10, 6).remove(0);
    let path = p(&d, "a.png");
    f.save(&path).unwrap();
    let info = probe(&path, &MediaLimits::default()).unwrap();
    assert_eq!((info.frame_count, info.container.as_str()), (1, "png"));
    assert_eq!(read_all(&path), vec![f.clone()]);
    let jpath = p(&d, "a.jpg");
    f.save(&jpath).unwrap();
    assert_eq!(sniff(&jpath).unwrap(), MediaFormat::Jpeg);
    let back = read_all(&jpath);
    assert_eq!(back.len(), 1);
    assert_eq!(back[0].dimensions(), (10, 6));
}

#[test]
fn tar_of_pngs_reads_in_natural_order_with_random_access() {
    let d = tmp();
    let frames = clip(4, 8, 6);
    let path = p(&d, "a.tar");
    let mut b = tar::Builder::new(std::fs::File::create(&path).unwrap());
    for (i, f) in frames.iter().enumerate().rev() {
        let bytes = png_bytes(f);
        let mut h = tar::Header::new_gnu();
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        h.set_cksum();
        b.append_data(&mut h, format!("clip/frame_{}.png", i + 1), &bytes[..])
            .unwrap();
    }
    b.finish().unwrap();
    drop(b);
    assert_eq!(sniff(&path).unwrap(), MediaFormat::Tar);
    assert_eq!(read_all(&path), frames);
    let mut src = open(&path, &MediaLimits::default(), d.path()).unwrap();
    assert_eq!(src.frame(2).unwrap(), frames[2]);
    assert_eq!(src.frame(0).unwrap(), frames[0]);
}

#[test]
fn writers_reject_bad_arguments_and_leave_no_file_when_abandoned() {
    let d = tmp();
    let path = p(&d, "a.y4m");
    let lim = MediaLimits::default();
    assert!(create_writer(&path, OutputFormat::Y4m, 0, 4, 25.0, &lim).is_err());
    assert!(create_writer(&path, OutputFormat::Y4m, 4, 4, f64::NAN, &lim).is_err());
    let mut sink = create_writer(&path, OutputFormat::Zip, 4, 4, 25.0, &lim).unwrap();
    sink.push(&clip(1, 4, 4)[0]).unwrap();
    assert!(sink.push(&clip(1, 5, 4)[0]).is_err());
    drop(sink);
    assert!(!path.exists());
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    let _ = NoProgress;
}

#[test]
fn y4m_422_and_mono_map_chroma_to_the_right_pixels() {
    let d = tmp();
    let path = p(&d, "c.y4m");
    // 4x2, C422: chroma is 2x2; left pair reddish (Cr high), right pair bluish (Cb high).
    let mut bytes = b"YUV4MPEG2 W4 H2 F25:1 C422\nFRAME\n".to_vec();
    bytes.extend_from_slice(&[126; 8]);
    bytes.extend_from_slice(&[128, 230, 128, 230]); // U rows
    bytes.extend_from_slice(&[230, 128, 230, 128]); // V rows
    std::fs::write(&path, &bytes).unwrap();
    let f = read_all(&path).remove(0);
    for y in 0..2 {
        for x in 0..4 {
            let px = f.get_pixel(x, y).0;
            if x < 2 {
                assert!(px[0] > 200 && px[2] < 160, "({x},{y}) {px:?}");
            } else {
                assert!(px[2] > 200 && px[0] < 160, "({x},{y}) {px:?}");
            }
        }
    }
    for tag in ["C420paldv", "C420mpeg2", "C420"] {
        let mut b = format!("YUV4MPEG2 W2 H2 F25:1 {tag}\nFRAME\n").into_bytes();
        b.extend_from_slice(&[235, 235, 16, 16, 128, 128]);
        std::fs::write(&path, &b).unwrap();
        let f = read_all(&path).remove(0);
        assert_eq!(f.get_pixel(1, 0).0, [255; 3], "{tag}");
        assert_eq!(f.get_pixel(0, 1).0, [0; 3], "{tag}");
    }
}

#[test]
fn tar_with_a_parent_directory_entry_is_rejected() {
    let d = tmp();
    let path = p(&d, "a.tar");
    let png = png_bytes(&clip(1, 4, 4)[0]);
    let mut b = tar::Builder::new(std::fs::File::create(&path).unwrap());
    let mut h = tar::Header::new_ustar();
    // The tar crate refuses to write `..` through set_path, so write the raw name.
    h.as_ustar_mut().unwrap().name[..8].copy_from_slice(b"../x.png");
    h.set_size(png.len() as u64);
    h.set_mode(0o644);
    h.set_cksum();
    b.append(&h, &png[..]).unwrap();
    b.finish().unwrap();
    drop(b);
    assert_eq!(sniff(&path).unwrap(), MediaFormat::Tar);
    let err = probe(&path, &MediaLimits::default()).unwrap_err();
    assert!(
        matches!(&err, CoreError::Corrupt(m) if m.contains("../x.png")),
        "{err}"
    );
}

/// Open and read every frame of `bytes` as a file; errors are fine, panics are not.
fn read_mangled(dir: &tempfile::TempDir, bytes: &[u8]) {
    let path = p(dir, "m.bin");
    std::fs::write(&path, bytes).unwrap();
    let lim = MediaLimits {
        max_frames: 1000,
        ..MediaLimits::default()
    };
    if matches!(sniff(&path), Ok(MediaFormat::Ffmpeg)) {
        return;
    }
    let _ = probe(&path, &lim);
    if let Ok(mut src) = open(&path, &lim, dir.path()) {
        for i in 0..src.info().frame_count.min(8) {
            let _ = src.frame(i);
            let _ = src.frame_rows(i, 0, 1);
        }
    }
}

mod mangled {
    use super::*;
    use proptest::prelude::*;

    fn samples() -> Vec<Vec<u8>> {
        let d = tmp();
        let mut out = Vec::new();
        for (name, fmt) in [("a.y4m", OutputFormat::Y4m), ("a.zip", OutputFormat::Zip)] {
            let path = p(&d, name);
            write_all(&path, fmt, &clip(3, 6, 4), 25.0);
            out.push(std::fs::read(&path).unwrap());
        }
        out.push(png_bytes(&clip(1, 5, 3)[0]));
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 96,
            rng_seed: proptest::test_runner::RngSeed::Fixed(11),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn mangled_files_give_errors_never_panics(
            which in 0usize..3,
            edits in proptest::collection::vec((any::<u16>(), any::<u8>()), 1..8),
            cut in any::<u16>(),
        ) {
            let mut bytes = samples().swap_remove(which);
            for (pos, val) in edits {
                // Half the edits land in the first 64 bytes, where the headers are.
                let span = if pos & 1 == 0 { bytes.len().min(64) } else { bytes.len() };
                let i = (pos as usize >> 1) % span;
                bytes[i] = val;
            }
            let keep = bytes.len() - (cut as usize % (bytes.len() / 2).max(1));
            bytes.truncate(keep);
            let d = tmp();
            read_mangled(&d, &bytes);
        }
    }
}
