//! The per-pixel statistic of [`super::static_camera`]: the X84 distance to
//! the static background (eq. 4.20) and, on dynamic labels (eq. 4.23), the
//! multi-modal test (step 5 of the module docs; §4.3.5's reasoning that
//! dynamic background keeps returning to the same colours while an actor
//! passes once).
//!
//! The test of a flagged pixel-frame only needs the observations that
//! *match* its colour (normalised distance ≤ τ): the `k`-th smallest
//! distance it reports is one of them, and the support and visit counts are
//! made of them. A match needs every channel within `reach_c` of the colour
//! (the largest integer difference whose squared normalised term is still
//! ≤ τ), so each neighbour's time series (pixel-major `u8`, [`PixelSeries`])
//! is scanned 16 frames at a time with integer comparisons, and exact
//! distances (a per-pixel table of the squared terms, the same `f32`
//! arithmetic as the direct formula) are computed for the few candidates
//! only. Matched frames are kept as a bit set, so the visit count is a walk
//! over set bits. The statistic is bit for bit the one of the direct
//! implementation (kept as the reference of the tests): the same neighbours
//! in the same order, the same early stop, the same `k`-th value.

use rayon::prelude::*;
use vsynth_core::geometry::BinaryMask;
use vsynth_core::lanes::Near;

use super::series::{PixelSeries, LANES};
use super::visits::WindowBounds;

/// Settings of the multi-modal test (from `StaticSegmentParams`).
#[derive(Debug, Clone, Copy)]
pub struct ModeTest {
    /// The χ²₃ threshold τ.
    pub tau: f32,
    /// Frames without a match that end a run (`run_gap`).
    pub run_gap: usize,
    /// Matches needed outside the own run (`k`).
    pub support: usize,
    /// Separate visits needed (`min_runs`).
    pub min_runs: usize,
    /// Radius of the supporting neighbourhood (`neighbourhood`).
    pub radius: usize,
}

/// The normalised squared distance with one pixel's σ: the squared terms
/// `((a − b)/σ_c)²` for integer differences up to the reach, where a term
/// alone still stays ≤ τ.
struct PixelMetric {
    /// Per channel, the squared term of each difference up to the reach
    /// (0 beyond it; never read there).
    sq: [[f32; 256]; 3],
    reach: [u8; 3],
}

impl PixelMetric {
    fn new(sigma: [f32; 3], tau: f32) -> Self {
        let mut sq = [[0f32; 256]; 3];
        let mut reach = [0u8; 3];
        for c in 0..3 {
            for d in 0..=255u8 {
                let e = d as f32 / sigma[c];
                let v = e * e;
                if v > tau {
                    break;
                }
                sq[c][d as usize] = v;
                // sq[c][0] = 0 ≤ τ, so the reach is at least 0.
                reach[c] = d;
            }
        }
        Self { sq, reach }
    }

    /// The distance from the per-channel differences, all within the reach
    /// (`((a−b)/σ)²` summed in channel order, as the direct formula does).
    fn dist(&self, d: [u8; 3]) -> f32 {
        self.sq[0][d[0] as usize] + self.sq[1][d[1] as usize] + self.sq[2][d[2] as usize]
    }
}

/// The X84 distance `Σ_c ((I_c − bg_c)/σ_c)²` of every frame of one pixel.
fn x84(rgb: [&[u8]; 3], bg: [u8; 3], sigma: [f32; 3], out: &mut [f32]) {
    let [r, g, b] = rgb;
    let bgf = bg.map(|v| v as f32);
    for (t, o) in out.iter_mut().enumerate() {
        let e0 = (r[t] as f32 - bgf[0]) / sigma[0];
        let e1 = (g[t] as f32 - bgf[1]) / sigma[1];
        let e2 = (b[t] as f32 - bgf[2]) / sigma[2];
        *o = e0 * e0 + e1 * e1 + e2 * e2;
    }
}

/// Call `hit(u, distance)` for every frame `u < n` outside `skip` (a
/// half-open range) whose colour at pixel `rgb` matches `p` (distance ≤ τ),
/// in increasing `u`.
fn scan(
    rgb: [&[u8]; 3],
    n: usize,
    p: [u8; 3],
    m: &PixelMetric,
    tau: f32,
    skip: (usize, usize),
    mut hit: impl FnMut(usize, f32),
) {
    let [r, g, b] = rgb;
    let near = Near::new(p, m.reach);
    let mut diffs = [[0u8; LANES]; 3];
    for (((rb, gb), bb), blk) in r
        .chunks_exact(LANES)
        .zip(g.chunks_exact(LANES))
        .zip(b.chunks_exact(LANES))
        .zip(0..)
    {
        let base = blk * LANES;
        if base >= n {
            break;
        }
        // The frames of the block that count: below `n`, outside `skip`.
        let mut wanted = u16::MAX;
        if base + LANES > n {
            wanted = lanes_below(n - base);
        }
        if skip.0 < base + LANES && skip.1 > base {
            let (a, z) = (skip.0.saturating_sub(base), (skip.1 - base).min(LANES));
            wanted &= !(lanes_below(z) & !lanes_below(a));
            if wanted == 0 {
                continue;
            }
        }
        // Every channel within its reach (16 lanes at once).
        let (Some(rl), Some(gl), Some(bl)) = (lane(rb), lane(gb), lane(bb)) else {
            continue;
        };
        let mut bits = near.mask_diffs(rl, gl, bl, &mut diffs) & wanted;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let d = m.dist([diffs[0][i], diffs[1][i], diffs[2][i]]);
            if d <= tau {
                hit(base + i, d);
            }
        }
    }
}

/// A block of a channel as the array the lane kernels take.
fn lane(c: &[u8]) -> Option<&[u8; LANES]> {
    c.try_into().ok()
}

/// The lanes `0..k` of a block as bits (all of them for `k ≥ LANES`).
fn lanes_below(k: usize) -> u16 {
    if k >= LANES {
        u16::MAX
    } else {
        (1u16 << k) - 1
    }
}

/// A bit set over the frames.
#[derive(Default)]
struct Frames(Vec<u64>);

impl Frames {
    fn reset(&mut self, n: usize) {
        self.0.clear();
        self.0.resize(n.div_ceil(64), 0);
    }
    fn set(&mut self, u: usize) {
        self.0[u / 64] |= 1 << (u % 64);
    }
    fn has(&self, u: usize) -> bool {
        self.0[u / 64] >> (u % 64) & 1 == 1
    }
    fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }
    /// Set frames in increasing order.
    fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        self.0.iter().enumerate().flat_map(|(k, &w)| {
            let mut w = w;
            std::iter::from_fn(move || {
                (w != 0).then(|| {
                    let b = w.trailing_zeros() as usize;
                    w &= w - 1;
                    64 * k + b
                })
            })
        })
    }
    /// Runs of set frames separated by more than `gap` frames (1 for none).
    fn visits(&self, gap: usize) -> usize {
        if gap >= 64 {
            return self.visits_by_walk(gap);
        }
        // A run starts at a set frame with no set frame in the `gap` frames
        // before it: the set bits not covered by the set shifted up by 1..=gap.
        let w = &self.0;
        let mut starts = 0usize;
        for k in 0..w.len() {
            let prev = if k > 0 { w[k - 1] } else { 0 };
            let mut covered = 0u64;
            for sh in 1..=gap as u32 {
                covered |= w[k] << sh | prev >> (64 - sh);
            }
            starts += (w[k] & !covered).count_ones() as usize;
        }
        starts.max(1)
    }
    /// [`Frames::visits`] frame by frame.
    fn visits_by_walk(&self, gap: usize) -> usize {
        let mut prev = None;
        let mut runs = 1;
        for u in self.iter() {
            if prev.is_some_and(|p| u - p > gap) {
                runs += 1;
            }
            prev = Some(u);
        }
        runs
    }
    /// `self` becomes the frames of `other` outside `lo..hi`.
    fn assign_outside(&mut self, other: &Frames, lo: usize, hi: usize) {
        self.0.clone_from(&other.0);
        for (k, w) in self.0.iter_mut().enumerate() {
            let (a, z) = (64 * k, 64 * k + 64);
            if hi <= a || lo >= z {
                continue;
            }
            let from = lo.saturating_sub(a) as u32;
            let to = (hi - a).min(64) as u32;
            let upto = |b: u32| if b >= 64 { u64::MAX } else { (1u64 << b) - 1 };
            *w &= !(upto(to) & !upto(from));
        }
    }
}

/// Per-thread buffers of one pixel's tests.
#[derive(Default)]
struct Scratch {
    own: Frames,
    own_dist: Vec<f32>,
    seen: Frames,
    matched: Vec<f32>,
    around: Vec<usize>,
}

/// The statistic of every pixel and frame, pixel-major (`n` values per
/// pixel): the X84 distance to `bg` with the pixel's σ, lowered on dynamic
/// pixels by the multi-modal test.
pub fn statistics(
    series: &PixelSeries,
    width: usize,
    bg: &[[u8; 3]],
    sigma: &[[f32; 3]],
    dynamic: &BinaryMask,
    test: &ModeTest,
) -> Vec<f32> {
    let n = series.n;
    let mut out = vec![0f32; series.pixels * n];
    if n == 0 {
        return out;
    }
    let testing = test.support < n && dynamic.data.iter().any(|&d| d);
    let bounds = testing.then(|| WindowBounds::new(series, width, test.radius, test.run_gap));
    out.par_chunks_mut(n)
        .enumerate()
        .for_each_init(Scratch::default, |s, (j, stat)| {
            x84(series.rgb(j), bg[j], sigma[j], stat);
            if let Some(bounds) = bounds.as_ref().filter(|_| dynamic.data[j]) {
                test_pixel(series, width, j, sigma[j], test, bounds, stat, s);
            }
        });
    out
}

/// The multi-modal test of every flagged frame of pixel `j` (see the module
/// docs of [`super::static_camera`], step 5).
#[allow(clippy::too_many_arguments)]
fn test_pixel(
    series: &PixelSeries,
    width: usize,
    j: usize,
    sigma: [f32; 3],
    test: &ModeTest,
    bounds: &WindowBounds,
    stat: &mut [f32],
    s: &mut Scratch,
) {
    let n = series.n;
    let height = series.pixels / width;
    let tau = test.tau;
    let gap = test.run_gap;
    let metric = PixelMetric::new(sigma, tau);
    let r = test.radius as isize;
    let (x, y) = ((j % width) as isize, (j / width) as isize);
    s.around.clear();
    for dy in -r..=r {
        for dx in -r..=r {
            let (a, b) = (x + dx, y + dy);
            if a >= 0 && b >= 0 && (a as usize) < width && (b as usize) < height {
                let k = b as usize * width + a as usize;
                if k != j {
                    s.around.push(k);
                }
            }
        }
    }
    s.own_dist.resize(n, 0.0);
    let own_rgb = series.rgb(j);
    for (t, slot) in stat.iter_mut().enumerate() {
        let flagged = *slot;
        if flagged <= tau {
            continue;
        }
        let p = series.at(j, t);
        // The pixel's own matches over all frames.
        s.own.reset(n);
        let (own, own_dist) = (&mut s.own, &mut s.own_dist);
        scan(own_rgb, n, p, &metric, tau, (0, 0), |u, d| {
            own.set(u);
            own_dist[u] = d;
        });
        // The own run: matches around t with gaps ≤ run_gap, widened by run_gap.
        let (mut lo, mut hi) = (t, t);
        let mut u = t;
        while u > 0 {
            u -= 1;
            if s.own.has(u) {
                lo = u;
            } else if lo - u > gap {
                break;
            }
        }
        u = t;
        while u + 1 < n {
            u += 1;
            if s.own.has(u) {
                hi = u;
            } else if u - hi > gap {
                break;
            }
        }
        let skip = (lo.saturating_sub(gap), hi + gap + 1);
        // Too few windows near the colour for `min_runs` visits: the test
        // fails whatever the scan finds (`super::visits`).
        if !bounds.may_visit(j, p, metric.reach, skip, n, test.min_runs) {
            continue;
        }
        // `count` is the length of the direct implementation's list of
        // matching times, which it de-duplicates only when the length
        // reaches the support.
        s.seen.assign_outside(&s.own, skip.0, skip.1);
        let mut count = s.seen.count();
        s.matched.clear();
        let mut enough = false;
        let (seen, matched) = (&mut s.seen, &mut s.matched);
        for u in seen.iter() {
            matched.push(s.own_dist[u]);
        }
        let check = |count: &mut usize, seen: &Frames| {
            if *count >= test.support {
                *count = seen.count();
                seen.visits(gap) >= test.min_runs
            } else {
                false
            }
        };
        if check(&mut count, seen) {
            enough = true;
        } else {
            for &k in &s.around {
                scan(series.rgb(k), n, p, &metric, tau, skip, |u, d| {
                    count += 1;
                    seen.set(u);
                    matched.push(d);
                });
                if check(&mut count, seen) {
                    enough = true;
                    break;
                }
            }
        }
        if enough {
            let kth = *s
                .matched
                .select_nth_unstable_by(test.support - 1, f32::total_cmp)
                .1;
            *slot = flagged.min(kth);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vsynth_core::rng::SplitMix64;

    /// The direct implementation the fast one replaces (every distance of
    /// every visited neighbour, the k-th smallest by selection), verbatim.
    #[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
    fn reference(
        raw: &[&[u8]],
        w: usize,
        h: usize,
        bg: &[[u8; 3]],
        sigma: &[[f32; 3]],
        dynamic: &BinaryMask,
        t: &ModeTest,
    ) -> Vec<f32> {
        let n = raw.len();
        let (tau, support, r) = (t.tau, t.support, t.radius as isize);
        let mut all = Vec::new();
        for j in 0..w * h {
            let bg = bg[j];
            let sg = sigma[j];
            let px = |t: usize, k: usize| [raw[t][3 * k], raw[t][3 * k + 1], raw[t][3 * k + 2]];
            let d = |a: [u8; 3], b: [u8; 3]| -> f32 {
                (0..3)
                    .map(|c| {
                        let e = (a[c] as f32 - b[c] as f32) / sg[c];
                        e * e
                    })
                    .sum()
            };
            let mut out: Vec<f32> = (0..n).map(|t| d(px(t, j), bg)).collect();
            if !dynamic.data[j] || support >= n {
                all.extend(out);
                continue;
            }
            let (x, y) = ((j % w) as isize, (j / w) as isize);
            let around: Vec<usize> = (-r..=r)
                .flat_map(|dy| (-r..=r).map(move |dx| (x + dx, y + dy)))
                .filter(|&(a, b)| a >= 0 && b >= 0 && (a as usize) < w && (b as usize) < h)
                .map(|(a, b)| b as usize * w + a as usize)
                .collect();
            let mut own = vec![0f32; n];
            let mut rest: Vec<f32> = Vec::new();
            let mut times: Vec<usize> = Vec::new();
            for tt in 0..n {
                if out[tt] <= tau {
                    continue;
                }
                let p = px(tt, j);
                for (u, dv) in own.iter_mut().enumerate() {
                    *dv = d(p, px(u, j));
                }
                let (mut lo, mut hi) = (tt, tt);
                let mut u = tt;
                while u > 0 {
                    u -= 1;
                    if own[u] <= tau {
                        lo = u;
                    } else if lo - u > t.run_gap {
                        break;
                    }
                }
                u = tt;
                while u + 1 < n {
                    u += 1;
                    if own[u] <= tau {
                        hi = u;
                    } else if u - hi > t.run_gap {
                        break;
                    }
                }
                let (lo, hi) = (lo.saturating_sub(t.run_gap), hi + t.run_gap);
                rest.clear();
                times.clear();
                let visits = |times: &mut Vec<usize>| {
                    times.sort_unstable();
                    times.dedup();
                    1 + times.windows(2).filter(|p| p[1] - p[0] > t.run_gap).count()
                };
                let mut enough = false;
                for &k in std::iter::once(&j).chain(around.iter().filter(|&&k| k != j)) {
                    for u in (0..n).filter(|u| *u < lo || *u > hi) {
                        let dv = if k == j { own[u] } else { d(p, px(u, k)) };
                        rest.push(dv);
                        if dv <= tau {
                            times.push(u);
                        }
                    }
                    if times.len() >= support && visits(&mut times) >= t.min_runs {
                        enough = true;
                        break;
                    }
                }
                if !enough || rest.len() < support {
                    continue;
                }
                let kth = *rest.select_nth_unstable_by(support - 1, f32::total_cmp).1;
                out[tt] = out[tt].min(kth);
            }
            all.extend(out);
        }
        all
    }

    /// A clip whose pixels switch between a few colour modes, with noise,
    /// a recurring mode and a one-off visitor, so that runs, matches and
    /// early stops all occur.
    fn clip(rng: &mut SplitMix64, w: usize, h: usize, n: usize) -> Vec<Vec<u8>> {
        let modes: Vec<[f64; 3]> = (0..4)
            .map(|_| [0, 1, 2].map(|_| rng.range(20.0, 235.0)))
            .collect();
        let mut frames = vec![vec![0u8; 3 * w * h]; n];
        for j in 0..w * h {
            let period = 3 + rng.below(12);
            let visit = (rng.below(n), 1 + rng.below(n / 3));
            for (t, f) in frames.iter_mut().enumerate() {
                let m = if (visit.0..visit.0 + visit.1).contains(&t) {
                    3
                } else if (t + j) % period < 2 {
                    1 + (j + t / period) % 2
                } else {
                    0
                };
                for c in 0..3 {
                    let v = modes[m][c] + 6.0 * rng.normal();
                    f[3 * j + c] = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        frames
    }

    #[test]
    fn the_fast_test_equals_the_direct_one_bit_for_bit_on_random_clips() {
        let mut rng = SplitMix64::new(2026);
        let (w, h) = (9, 7);
        let mut lowered = 0usize;
        for case in 0..40 {
            let n = [17, 40, 64, 77][case % 4];
            let frames = clip(&mut rng, w, h, n);
            let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
            let series = PixelSeries::from_frames(&raw, w * h);
            let bg: Vec<[u8; 3]> = (0..w * h).map(|j| series.at(j, 0)).collect();
            let sigma: Vec<[f32; 3]> = (0..w * h)
                .map(|_| [0, 1, 2].map(|_| rng.range(2.0, 30.0) as f32))
                .collect();
            let dynamic = BinaryMask::from_fn(w, h, |x, y| (x + y + case) % 5 != 0);
            let test = ModeTest {
                tau: [16.27, 7.8, 40.0][case % 3],
                run_gap: case % 5,
                support: 1 + (case * 7) % 12,
                min_runs: case % 4,
                radius: case % 3,
            };
            let fast = statistics(&series, w, &bg, &sigma, &dynamic, &test);
            let slow = reference(&raw, w, h, &bg, &sigma, &dynamic, &test);
            assert_eq!(fast.len(), slow.len());
            for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "case {case} ({test:?}), value {i}"
                );
            }
            let x84: Vec<f32> = {
                let none = BinaryMask::new(w, h, false);
                statistics(&series, w, &bg, &sigma, &none, &test)
            };
            lowered += fast.iter().zip(&x84).filter(|(a, b)| a < b).count();
        }
        // The test did lower many statistics (it is not vacuous).
        assert!(lowered > 1000, "{lowered}");
    }

    #[test]
    fn matches_are_found_exactly_at_the_reach_of_every_channel() {
        let sigma = [4.0, 7.3, 12.0];
        let tau = 16.27;
        let m = PixelMetric::new(sigma, tau);
        for (c, &sg) in sigma.iter().enumerate() {
            let e = |d: u8| {
                let e = d as f32 / sg;
                e * e
            };
            let reach = m.reach[c];
            assert!(e(reach) <= tau && e(reach + 1) > tau, "channel {c}");
        }
        // One pixel, 20 frames: a grey ramp; the scan finds the frames within τ.
        let n = 20;
        let ch: Vec<u8> = (0..32)
            .map(|t| if t < n { 100 + 3 * t as u8 } else { 0 })
            .collect();
        let rgb = [ch.as_slice(), ch.as_slice(), ch.as_slice()];
        let p = [130, 130, 130];
        let mut hits = Vec::new();
        scan(rgb, n, p, &m, tau, (9, 11), |u, d| hits.push((u, d)));
        let direct: Vec<(usize, f32)> = (0..n)
            .filter(|u| !(9..11).contains(u))
            .map(|u| {
                let d: f32 = (0..3)
                    .map(|c| {
                        let e = (p[c] as f32 - ch[u] as f32) / sigma[c];
                        e * e
                    })
                    .sum();
                (u, d)
            })
            .filter(|&(_, d)| d <= tau)
            .collect();
        assert_eq!(hits, direct);
        assert!(!hits.is_empty());
    }

    #[test]
    fn lanes_below_k_are_the_low_k_bits() {
        assert_eq!(
            (lanes_below(0), lanes_below(3), lanes_below(99)),
            (0, 7, u16::MAX)
        );
    }

    #[test]
    fn visits_count_runs_of_frames_separated_by_more_than_the_gap() {
        let mut f = Frames::default();
        f.reset(130);
        for u in [0, 2, 3, 10, 64, 65, 129] {
            f.set(u);
        }
        assert_eq!(f.iter().collect::<Vec<_>>(), vec![0, 2, 3, 10, 64, 65, 129]);
        assert_eq!(f.count(), 7);
        assert_eq!(f.visits(3), 4);
        assert_eq!(f.visits(0), 7);
        assert_eq!(f.visits(1), 5);
        assert_eq!(f.visits(100), 1);
        for gap in [0, 1, 3, 7, 63, 64, 200] {
            assert_eq!(f.visits(gap), f.visits_by_walk(gap), "gap {gap}");
        }
        let mut g = Frames::default();
        g.reset(130);
        g.assign_outside(&f, 3, 65);
        assert_eq!(g.iter().collect::<Vec<_>>(), vec![0, 2, 65, 129]);
        g.assign_outside(&f, 0, 0);
        assert_eq!(g.iter().collect::<Vec<_>>(), f.iter().collect::<Vec<_>>());
        g.assign_outside(&f, 64, 200);
        assert_eq!(g.iter().collect::<Vec<_>>(), vec![0, 2, 3, 10]);
        f.reset(10);
        assert_eq!((f.count(), f.visits(3)), (0, 1));
    }
}
