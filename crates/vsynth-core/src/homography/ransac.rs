//! Generic RANSAC [Fischler 81] over any model with minimal samples,
//! adaptive iteration count and a seeded generator (thesis §4.3.2.1).

use crate::rng::SplitMix64;
use crate::CoreError;

/// A model family RANSAC can fit.
pub trait Estimator {
    type Datum;
    type Model: Clone;
    /// Size of a minimal sample.
    const MIN_SAMPLES: usize;
    /// Fit a model to `data` (a minimal sample or an over-determined inlier
    /// set); `None` for degenerate data.
    fn fit(&self, data: &[&Self::Datum]) -> Option<Self::Model>;
    /// Squared error of `datum` under `model` (compared with the threshold).
    fn residual(&self, model: &Self::Model, datum: &Self::Datum) -> f64;
    /// `residual(model, datum) <= threshold`; override with a cheaper test
    /// giving the same answer (e.g. one that stops at a partial sum).
    fn is_inlier(&self, model: &Self::Model, datum: &Self::Datum, threshold: f64) -> bool {
        self.residual(model, datum) <= threshold
    }
}

/// Parameters of [`ransac`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RansacParams {
    /// A datum is an inlier when its residual is ≤ this (same units as
    /// [`Estimator::residual`], e.g. squared pixels).
    pub threshold: f64,
    /// Desired probability of drawing at least one all-inlier sample.
    pub confidence: f64,
    /// Iteration cap (the adaptive count never exceeds it).
    pub max_iterations: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            threshold: 4.0,
            confidence: 0.999,
            max_iterations: 2000,
            seed: 0x5eed,
        }
    }
}

/// The best model and its consensus set.
#[derive(Debug, Clone)]
pub struct RansacResult<M> {
    pub model: M,
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    pub iterations: usize,
}

/// Find the model with the largest consensus, re-fit it on its inliers
/// (keeping the re-fit when it does not lose support) and classify again.
pub fn ransac<E: Estimator>(
    est: &E,
    data: &[E::Datum],
    params: &RansacParams,
) -> Result<RansacResult<E::Model>, CoreError> {
    if !(params.threshold.is_finite() && params.threshold > 0.0) {
        return Err(CoreError::invalid(
            "threshold",
            "a positive number",
            params.threshold,
        ));
    }
    if !(params.confidence > 0.0 && params.confidence < 1.0) {
        return Err(CoreError::invalid(
            "confidence",
            "in (0, 1)",
            params.confidence,
        ));
    }
    if params.max_iterations == 0 {
        return Err(CoreError::invalid("max_iterations", "≥ 1", 0));
    }
    let n = data.len();
    let k = E::MIN_SAMPLES;
    if n < k {
        return Err(CoreError::invalid("data", format!("at least {k} items"), n));
    }
    let mut rng = SplitMix64::new(params.seed);
    // Hypotheses are verified in a fixed random order of the data, so that
    // the sequential test below sees a fair sample of it however the caller
    // ordered the data (e.g. by image position). Its own generator: the
    // minimal samples are the same as without the test.
    let mut order: Vec<&E::Datum> = data.iter().collect();
    let mut shuffle = SplitMix64::new(params.seed ^ 0x9e37_79b9_7f4a_7c15);
    for i in (1..n).rev() {
        order.swap(i, shuffle.below(i + 1));
    }
    let mut sprt = Sprt::new(n);
    let mut idx = Vec::with_capacity(k);
    let mut sample: Vec<&E::Datum> = Vec::with_capacity(k);
    let mut best: Option<(E::Model, usize)> = None;
    let mut needed = params.max_iterations;
    let mut it = 0;
    while it < needed.min(params.max_iterations) {
        it += 1;
        rng.sample_distinct(n, k, &mut idx);
        sample.clear();
        sample.extend(idx.iter().map(|&i| &data[i]));
        let Some(model) = est.fit(&sample) else {
            continue;
        };
        // Score, stopping once the model can no longer beat the best count
        // (it replaces the best only with strictly more inliers), or once the
        // sequential probability ratio test calls it bad.
        let best_count = best.as_ref().map_or(0, |(_, c)| *c);
        let test = best.is_some().then(|| sprt.test());
        let mut count = 0;
        let mut rejected = false;
        let mut log_lr = 0.0;
        for (i, d) in order.iter().enumerate() {
            let inlier = est.is_inlier(&model, d, params.threshold);
            count += usize::from(inlier);
            if let Some(t) = &test {
                log_lr += if inlier {
                    t.inlier_step
                } else {
                    t.outlier_step
                };
                if log_lr > t.log_a {
                    sprt.rejected(count, i + 1);
                    rejected = true;
                    break;
                }
            }
            if best.is_some() && count + (n - 1 - i) <= best_count {
                rejected = true;
                break;
            }
        }
        if !rejected && best.as_ref().is_none_or(|(_, c)| count > *c) {
            best = Some((model, count));
            sprt.set_inlier_ratio(count as f64 / n as f64);
            // Adaptive count: N = log(1-p) / log(1 - w^k·(1 - α)), where α
            // is the chance that the test rejects a good model.
            let w = count as f64 / n as f64;
            let pk = w.powi(k as i32) * (1.0 - sprt.false_rejection());
            needed = if pk >= 1.0 - 1e-12 {
                it
            } else if pk <= 0.0 {
                params.max_iterations
            } else {
                ((1.0 - params.confidence).ln() / (1.0 - pk).ln())
                    .ceil()
                    .max(1.0) as usize
            };
        }
    }
    let (mut model, _) = best.ok_or_else(|| {
        CoreError::invalid("data", "a non-degenerate sample", "only degenerate samples")
    })?;
    let classify = |m: &E::Model| -> Vec<bool> {
        data.iter()
            .map(|d| est.is_inlier(m, d, params.threshold))
            .collect()
    };
    let mut inliers = classify(&model);
    let mut count = inliers.iter().filter(|b| **b).count();
    // Least-squares re-fit on the consensus set, while it keeps or gains support.
    for _ in 0..3 {
        let set: Vec<&E::Datum> = data
            .iter()
            .zip(&inliers)
            .filter(|(_, b)| **b)
            .map(|(d, _)| d)
            .collect();
        let Some(refit) = est.fit(&set) else { break };
        let new_in = classify(&refit);
        let new_count = new_in.iter().filter(|b| **b).count();
        if new_count < count {
            break;
        }
        let same = new_in == inliers;
        model = refit;
        inliers = new_in;
        count = new_count;
        if same {
            break;
        }
    }
    Ok(RansacResult {
        model,
        inliers,
        inlier_count: count,
        iterations: it,
    })
}

/// Wald's sequential probability ratio test of a hypothesis during
/// verification (Matas & Chum, "Randomized RANSAC with sequential probability
/// ratio test", ICCV 2005): each datum multiplies the likelihood ratio of
/// "bad model" against "good model" by `δ/ε` when it agrees with the model and
/// by `(1−δ)/(1−ε)` when it does not; the model is rejected once the ratio
/// exceeds `A`. `ε` is the inlier ratio of the best model so far, `δ` the mean
/// agreement of the rejected ones, and `A` the optimal threshold for a model
/// that costs about 200 datum checks to fit.
struct Sprt {
    n: usize,
    epsilon: f64,
    delta: f64,
    /// Sums over rejected models of their agreeing and checked data.
    agreed: usize,
    checked: usize,
    log_a: f64,
}

/// The test's per-datum steps and threshold, fixed for one hypothesis.
struct SprtTest {
    inlier_step: f64,
    outlier_step: f64,
    /// `ln A`; infinite when the test cannot tell the two apart.
    log_a: f64,
}

impl Sprt {
    /// Cost of a model fit in datum checks (`t_M` of the paper).
    const MODEL_COST: f64 = 200.0;

    fn new(n: usize) -> Self {
        let mut s = Self {
            n,
            epsilon: 0.1,
            delta: 0.01,
            agreed: 0,
            checked: 0,
            log_a: f64::INFINITY,
        };
        s.update_threshold();
        s
    }

    fn test(&self) -> SprtTest {
        if !(self.epsilon > 1.5 * self.delta && self.epsilon < 1.0) {
            return SprtTest {
                inlier_step: 0.0,
                outlier_step: 0.0,
                log_a: f64::INFINITY,
            };
        }
        SprtTest {
            inlier_step: (self.delta / self.epsilon).ln(),
            outlier_step: ((1.0 - self.delta) / (1.0 - self.epsilon)).ln(),
            log_a: self.log_a,
        }
    }

    fn set_inlier_ratio(&mut self, epsilon: f64) {
        self.epsilon = epsilon;
        self.update_threshold();
    }

    /// A model was rejected after `checked` data, `agreed` of them inliers.
    fn rejected(&mut self, agreed: usize, checked: usize) {
        self.agreed += agreed;
        self.checked += checked;
        // Re-estimate δ when it has moved by more than 5 %.
        let d = ((self.agreed as f64 + 1.0) / (self.checked as f64 + 100.0)).clamp(1e-4, 0.5);
        if (d - self.delta).abs() > 0.05 * self.delta {
            self.delta = d;
            self.update_threshold();
        }
    }

    /// `A* = t_M·C + 1 + ln A*` (fixed point), with
    /// `C = (1−δ) ln((1−δ)/(1−ε)) + δ ln(δ/ε)`.
    fn update_threshold(&mut self) {
        let (e, d) = (self.epsilon, self.delta);
        if !(e > 1.5 * d && e < 1.0) || self.n == 0 {
            self.log_a = f64::INFINITY;
            return;
        }
        let c = (1.0 - d) * ((1.0 - d) / (1.0 - e)).ln() + d * (d / e).ln();
        let k = Self::MODEL_COST * c + 1.0;
        let mut a = k;
        for _ in 0..10 {
            a = k + a.ln();
        }
        self.log_a = a.ln();
    }

    /// Probability that the test rejects a good model: about `1/A`.
    fn false_rejection(&self) -> f64 {
        (-self.log_a).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lines y = a x + b through two points.
    struct Line;
    impl Estimator for Line {
        type Datum = [f64; 2];
        type Model = (f64, f64);
        const MIN_SAMPLES: usize = 2;
        fn fit(&self, d: &[&[f64; 2]]) -> Option<(f64, f64)> {
            let n = d.len() as f64;
            let (sx, sy) = (
                d.iter().map(|p| p[0]).sum::<f64>(),
                d.iter().map(|p| p[1]).sum::<f64>(),
            );
            let sxx: f64 = d.iter().map(|p| p[0] * p[0]).sum();
            let sxy: f64 = d.iter().map(|p| p[0] * p[1]).sum();
            let den = n * sxx - sx * sx;
            if den.abs() < 1e-12 {
                return None;
            }
            let a = (n * sxy - sx * sy) / den;
            Some((a, (sy - a * sx) / n))
        }
        fn residual(&self, m: &(f64, f64), p: &[f64; 2]) -> f64 {
            (p[1] - m.0 * p[0] - m.1).powi(2)
        }
    }

    #[test]
    fn finds_a_line_among_forty_percent_outliers_reproducibly() {
        let mut rng = SplitMix64::new(3);
        let mut data = Vec::new();
        for i in 0..60 {
            let x = i as f64;
            data.push([x, 2.0 * x + 1.0 + 0.1 * (rng.unit() - 0.5)]);
        }
        for _ in 0..40 {
            data.push([rng.unit() * 60.0, rng.unit() * 200.0 - 50.0]);
        }
        let p = RansacParams {
            threshold: 0.25,
            ..RansacParams::default()
        };
        let r = ransac(&Line, &data, &p).unwrap();
        assert!(
            (r.model.0 - 2.0).abs() < 0.01 && (r.model.1 - 1.0).abs() < 0.2,
            "{:?}",
            r.model
        );
        assert!(r.inliers[..60].iter().all(|b| *b));
        assert!(r.inlier_count < 66);
        let r2 = ransac(&Line, &data, &p).unwrap();
        assert_eq!(r.inliers, r2.inliers);
        assert!(
            r.iterations < p.max_iterations,
            "adaptive stop: {}",
            r.iterations
        );
    }

    #[test]
    fn data_sorted_inliers_first_is_scored_fairly_by_the_sequential_test() {
        // Outliers first, then the line: the test sees the data shuffled,
        // so a good model is not rejected on a run of leading outliers.
        let mut rng = SplitMix64::new(9);
        let mut data: Vec<[f64; 2]> = (0..300)
            .map(|_| [rng.unit() * 100.0, rng.unit() * 400.0 - 100.0])
            .collect();
        data.extend((0..200).map(|i| [i as f64 * 0.5, 3.0 - 0.5 * i as f64 * 0.5]));
        let p = RansacParams {
            threshold: 0.01,
            ..RansacParams::default()
        };
        let r = ransac(&Line, &data, &p).unwrap();
        assert!(r.inliers[300..].iter().all(|b| *b), "{:?}", r.model);
        assert!((r.model.0 + 0.5).abs() < 1e-9 && (r.model.1 - 3.0).abs() < 1e-9);
    }

    #[test]
    fn the_sequential_test_rejects_a_bad_model_within_a_few_data() {
        let mut s = Sprt::new(1000);
        s.set_inlier_ratio(0.6);
        let t = s.test();
        // A model no datum agrees with is rejected after a handful of checks.
        let steps = (t.log_a / t.outlier_step).ceil();
        assert!(steps > 1.0 && steps < 12.0, "{steps}");
        // The chance of rejecting a good model is small.
        assert!(s.false_rejection() < 0.02, "{}", s.false_rejection());
    }

    #[test]
    fn too_few_data_and_bad_params_are_errors() {
        assert!(ransac(&Line, &[[0.0, 0.0]], &RansacParams::default()).is_err());
        let bad = RansacParams {
            confidence: 1.0,
            ..RansacParams::default()
        };
        assert!(ransac(&Line, &[[0.0, 0.0], [1.0, 1.0]], &bad).is_err());
    }
}
