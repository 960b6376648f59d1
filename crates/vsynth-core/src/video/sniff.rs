//! Format detection by magic bytes (file names are never trusted).

use std::io::Read;
use std::path::Path;

use super::MediaFormat;
use crate::CoreError;

/// Bytes needed to see every signature we know (the TAR magic sits at 257).
const SNIFF_LEN: usize = 512;

pub(crate) fn sniff_path(path: &Path) -> Result<MediaFormat, CoreError> {
    let mut file = std::fs::File::open(path)?;
    let mut buf = Vec::with_capacity(SNIFF_LEN);
    file.by_ref().take(SNIFF_LEN as u64).read_to_end(&mut buf)?;
    Ok(sniff_bytes(&buf))
}

/// Classify a file from its first (up to 512) bytes.
pub(crate) fn sniff_bytes(head: &[u8]) -> MediaFormat {
    if head.starts_with(b"YUV4MPEG2 ") {
        MediaFormat::Y4m
    } else if head.starts_with(b"PK\x03\x04") || head.starts_with(b"PK\x05\x06") {
        MediaFormat::Zip
    } else if head.get(257..262) == Some(b"ustar") {
        MediaFormat::Tar
    } else if head.starts_with(b"\x89PNG\r\n\x1a\n") {
        MediaFormat::Png
    } else if head.starts_with(b"\xff\xd8\xff") {
        MediaFormat::Jpeg
    } else {
        MediaFormat::Ffmpeg
    }
}

/// True when the head looks like text (a playlist, a concat list, HTML...):
/// such files go to no demuxer, so ffmpeg never follows paths they name.
pub(crate) fn looks_like_text(head: &[u8]) -> bool {
    if head.is_empty() {
        return false;
    }
    let text = head
        .iter()
        .filter(|&&b| {
            b == b'\n' || b == b'\r' || b == b'\t' || (0x20..0x7f).contains(&b) || b >= 0x80
        })
        .count();
    // Binary containers have NULs and control bytes in their first few hundred bytes.
    !head.contains(&0) && text * 100 >= head.len() * 95
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_magic_is_recognised_and_unknown_bytes_go_to_ffmpeg() {
        assert_eq!(sniff_bytes(b"YUV4MPEG2 W2 H2\n"), MediaFormat::Y4m);
        assert_eq!(sniff_bytes(b"PK\x03\x04rest"), MediaFormat::Zip);
        assert_eq!(sniff_bytes(b"PK\x05\x06\0\0"), MediaFormat::Zip);
        let mut tar = vec![0u8; 512];
        tar[257..262].copy_from_slice(b"ustar");
        assert_eq!(sniff_bytes(&tar), MediaFormat::Tar);
        assert_eq!(sniff_bytes(b"\x89PNG\r\n\x1a\n...."), MediaFormat::Png);
        assert_eq!(sniff_bytes(b"\xff\xd8\xff\xe0"), MediaFormat::Jpeg);
        assert_eq!(sniff_bytes(b"\0\0\0\x20ftypisom"), MediaFormat::Ffmpeg);
        assert_eq!(sniff_bytes(b""), MediaFormat::Ffmpeg);
        assert_eq!(sniff_bytes(b"YUV4MPEG2"), MediaFormat::Ffmpeg);
    }

    #[test]
    fn playlists_look_like_text_and_containers_do_not() {
        assert!(looks_like_text(b"#EXTM3U\n#EXTINF:10,\n/etc/passwd\n"));
        assert!(looks_like_text(b"ffconcat version 1.0\nfile a.mp4\n"));
        assert!(!looks_like_text(b"\0\0\0\x20ftypisom\0\0\x02\0"));
    }
}
