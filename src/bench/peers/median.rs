//! Pair `median` (thesis §2.3.1.1): the temporal median of 200 frames of
//! 1920×1080 RGB, `background.median`'s kernel
//! (`vsynth_core::background::temporal_median`) against `np.median(axis=0)`.
//! Quality: exactness — vsynth's lower median must equal numpy's
//! `np.partition` lower median byte for byte (`median_exact`,
//! `median_mismatch_values`). numpy's median is single-threaded: its one-
//! and two-thread figures are the same run.

use std::io::Write;

use vsynth_core::background::{temporal_median, MedianParams};
use vsynth_core::video::MemorySource;
use vsynth_core::{Frame, NoProgress};

use super::{
    in_pool, scratch, skipped, speed_metrics, time_ms, BenchError, Metrics, Peer, PeerOutcome,
    THREADS,
};

/// `n` frames of `w × h` uniform random bytes (xorshift64).
pub fn noise_frames(w: u32, h: u32, n: usize, seed: u64) -> Vec<Frame> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            let mut f = Frame::new(w, h);
            for p in f.iter_mut() {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                *p = (s >> 56) as u8;
            }
            f
        })
        .collect()
}

/// Values that differ between two equally sized byte images.
pub fn mismatches(a: &[u8], b: &[u8]) -> usize {
    if a.len() != b.len() {
        return a.len().max(b.len());
    }
    a.iter().zip(b).filter(|(x, y)| x != y).count()
}

pub fn run(peer: &Peer, quick: bool) -> Result<Metrics, BenchError> {
    let (w, h, n, reps) = if quick {
        (640u32, 360u32, 50usize, 3usize)
    } else {
        (1920, 1080, 200, 3)
    };
    let frames = noise_frames(w, h, n, 0x9e37_79b9_7f4a_7c15);
    let dir = scratch("median")?;
    let path = dir.path().join("frames.u8");
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        for fr in &frames {
            f.write_all(fr.as_raw())?;
        }
        f.flush()?;
    }
    let mut src = MemorySource::new(frames, 25.0)?;
    let params = MedianParams::default();
    let mut vs = [0.0; 2];
    let mut bg = None;
    for (i, &t) in THREADS.iter().enumerate() {
        let (times, out) = in_pool(t, || {
            time_ms(reps, || temporal_median(&mut src, &params, &NoProgress))
        })?;
        vs[i] = super::median_of(&times);
        bg = Some(out?);
    }
    drop(src);
    let bg = bg.ok_or("no median run")?;
    let lower_path = dir.path().join("lower_median.u8");
    let req = serde_json::json!({
        "pair": "median",
        "reps": reps,
        "threads": [1],
        "inputs": {"frames": {"path": path, "dtype": "u1", "shape": [n, h, w, 3]}},
        "out": {"lower_median": lower_path},
    });
    let reply = match peer.call(dir.path(), &req)? {
        PeerOutcome::Missing(why) => return Ok(skipped("median", &why, vs)),
        PeerOutcome::Ran(r) => r,
    };
    let np = reply.median_ms("np_median", 1)?;
    let lower = std::fs::read(&lower_path)?;
    let bad = mismatches(bg.as_raw(), &lower);
    let mut m = speed_metrics("median", vs, [np, np]);
    m.insert("median_mismatch_values".into(), bad as f64);
    m.insert("median_exact".into(), f64::from(u8::from(bad == 0)));
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mismatches_count_differing_values_and_a_size_difference_is_a_mismatch() {
        assert_eq!(mismatches(&[1, 2, 3], &[1, 2, 3]), 0);
        assert_eq!(mismatches(&[1, 2, 3], &[1, 0, 0]), 2);
        assert_eq!(mismatches(&[1, 2, 3], &[1, 2]), 3);
    }

    #[test]
    fn noise_frames_are_reproducible_and_not_constant() {
        let a = noise_frames(8, 4, 2, 7);
        let b = noise_frames(8, 4, 2, 7);
        assert_eq!(a, b);
        assert_ne!(a[0], a[1]);
    }
}
