//! Scenarios for the synthesis stage (thesis §2.4: normal traffic, a jam, a
//! sudden stop, a vehicle driving backwards): vehicle instances with entry
//! times and speed profiles over model time, and presets that build such
//! scenarios from a scene by themselves.

use serde::{Deserialize, Serialize};

use crate::scene::Scene;
use crate::TrafficError;

/// When a speed-profile phase ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseEnd {
    /// When the vehicle reaches this fraction (0..1) of its model span
    /// (from below when driving forward, from above when reversing).
    Fraction(f64),
    /// After this many seconds in the phase (including its ramp).
    Seconds(f64),
    /// Never: the last phase.
    Forever,
}

/// One phase: ramp the speed factor linearly to `target` over `ramp_s` seconds, then hold it.
/// Factor 1 = the vehicle's original speed; 0 = stopped; negative = backwards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    pub target: f64,
    #[serde(default)]
    pub ramp_s: f64,
    pub until: PhaseEnd,
}

/// A piecewise speed profile over model time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedProfile {
    /// Speed factor at entry.
    pub initial: f64,
    /// Phases in order; after the last one the final factor is kept.
    #[serde(default)]
    pub phases: Vec<Phase>,
}

impl Default for SpeedProfile {
    fn default() -> Self {
        Self::constant(1.0)
    }
}

impl SpeedProfile {
    /// Drive at a constant factor.
    pub fn constant(factor: f64) -> Self {
        Self {
            initial: factor,
            phases: vec![],
        }
    }
    /// Drive at `factor`, decelerate over `decel_s` to a stop at fraction `at`, wait `hold_s`, resume over `resume_s`.
    pub fn stop_and_go(factor: f64, at: f64, decel_s: f64, hold_s: f64, resume_s: f64) -> Self {
        Self {
            initial: factor,
            phases: vec![
                Phase {
                    target: factor,
                    ramp_s: 0.0,
                    until: PhaseEnd::Fraction(at),
                },
                Phase {
                    target: 0.0,
                    ramp_s: decel_s,
                    until: PhaseEnd::Seconds(decel_s + hold_s),
                },
                Phase {
                    target: factor,
                    ramp_s: resume_s,
                    until: PhaseEnd::Forever,
                },
            ],
        }
    }
}

/// The runtime state of a profile.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileState {
    phase: usize,
    t_in_phase: f64,
    start: f64,
    factor: f64,
}

impl ProfileState {
    pub fn new(p: &SpeedProfile) -> Self {
        Self {
            phase: 0,
            t_in_phase: 0.0,
            start: p.initial,
            factor: p.initial,
        }
    }

    /// Advance by `dt` seconds at span fraction `frac`; returns the desired factor.
    pub fn step(&mut self, p: &SpeedProfile, frac: f64, dt: f64) -> f64 {
        while let Some(ph) = p.phases.get(self.phase) {
            let done = match ph.until {
                PhaseEnd::Fraction(f) => {
                    if ph.target >= 0.0 {
                        frac >= f
                    } else {
                        frac <= f
                    }
                }
                PhaseEnd::Seconds(s) => self.t_in_phase >= s,
                PhaseEnd::Forever => false,
            };
            if !done {
                break;
            }
            self.phase += 1;
            self.t_in_phase = 0.0;
            self.start = self.factor;
        }
        if let Some(ph) = p.phases.get(self.phase) {
            let r = if ph.ramp_s > 0.0 {
                (self.t_in_phase / ph.ramp_s).min(1.0)
            } else {
                1.0
            };
            self.factor = self.start + (ph.target - self.start) * r;
            self.t_in_phase += dt;
        }
        self.factor
    }
}

/// One vehicle of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleInstance {
    /// The vehicle model: its id in the scene, or `#index`.
    pub vehicle: String,
    /// Seconds after the start when the vehicle enters (it waits while its lane entry is blocked).
    pub entry_s: f64,
    #[serde(default)]
    pub profile: SpeedProfile,
    /// Fraction (0..1) of its model span where the vehicle enters.
    #[serde(default)]
    pub start_fraction: f64,
}

/// A traffic scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub duration_s: f64,
    pub fps: f64,
    pub instances: Vec<VehicleInstance>,
    /// Seeds everything random in synthesis (sensor noise).
    #[serde(default)]
    pub seed: u64,
    /// Let vehicles overlap instead of braking for each other.
    #[serde(default)]
    pub allow_overlap: bool,
}

impl Scenario {
    /// Number of output frames.
    pub fn frame_count(&self) -> u64 {
        (self.duration_s * self.fps).round().max(0.0) as u64
    }

    /// Check the scenario against `scene`; returns the model index of every instance.
    pub fn validate(&self, scene: &Scene) -> Result<Vec<usize>, TrafficError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(TrafficError::invalid(
                "duration_s",
                "a positive number of seconds",
                self.duration_s,
            ));
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 240.0) {
            return Err(TrafficError::invalid(
                "fps",
                "a frame rate in (0, 240]",
                self.fps,
            ));
        }
        if self.frame_count() > 1_000_000 {
            return Err(TrafficError::invalid(
                "duration_s",
                "at most 1e6 frames",
                self.frame_count(),
            ));
        }
        let mut out = Vec::with_capacity(self.instances.len());
        for (i, inst) in self.instances.iter().enumerate() {
            let who = format!("instance {i}");
            let Some(v) = scene.vehicle_index(&inst.vehicle) else {
                let known: Vec<&str> = scene.vehicles.iter().map(|v| v.id.as_str()).collect();
                return Err(TrafficError::invalid_vehicle(
                    who,
                    format!("instances[{i}].vehicle"),
                    format!("one of {known:?} or #index"),
                    format!("{:?}", inst.vehicle),
                ));
            };
            if !(inst.entry_s.is_finite() && inst.entry_s >= 0.0) {
                return Err(TrafficError::invalid_vehicle(
                    who,
                    format!("instances[{i}].entry_s"),
                    "a non-negative number",
                    inst.entry_s,
                ));
            }
            if !(0.0..1.0).contains(&inst.start_fraction) {
                return Err(TrafficError::invalid_vehicle(
                    who,
                    format!("instances[{i}].start_fraction"),
                    "a fraction in [0, 1)",
                    inst.start_fraction,
                ));
            }
            if !inst.profile.initial.is_finite() || inst.profile.initial.abs() > 20.0 {
                return Err(TrafficError::invalid_vehicle(
                    who,
                    format!("instances[{i}].profile.initial"),
                    "a factor in -20..20",
                    inst.profile.initial,
                ));
            }
            for (j, ph) in inst.profile.phases.iter().enumerate() {
                let f = |s: &str| format!("instances[{i}].profile.phases[{j}].{s}");
                if !ph.target.is_finite() || ph.target.abs() > 20.0 {
                    return Err(TrafficError::invalid_vehicle(
                        &who,
                        f("target"),
                        "a factor in -20..20",
                        ph.target,
                    ));
                }
                if !(ph.ramp_s.is_finite() && ph.ramp_s >= 0.0) {
                    return Err(TrafficError::invalid_vehicle(
                        &who,
                        f("ramp_s"),
                        "a non-negative number",
                        ph.ramp_s,
                    ));
                }
                match ph.until {
                    PhaseEnd::Fraction(x) if !(0.0..=1.0).contains(&x) => {
                        return Err(TrafficError::invalid_vehicle(
                            &who,
                            f("until"),
                            "a fraction in [0, 1]",
                            x,
                        ));
                    }
                    PhaseEnd::Seconds(s) if !(s.is_finite() && s >= 0.0) => {
                        return Err(TrafficError::invalid_vehicle(
                            &who,
                            f("until"),
                            "a non-negative number of seconds",
                            s,
                        ));
                    }
                    _ => {}
                }
            }
            out.push(v);
        }
        Ok(out)
    }
}

/// The scenario generator: core's SplitMix64 on a salted seed, so a
/// scenario's seed does not share a stream with other users of the same seed.
pub type Rng = vsynth_core::rng::SplitMix64;

/// A generator for scenario `seed` (salted; see [`Rng`]).
pub fn rng(seed: u64) -> Rng {
    Rng::new(seed ^ 0x5DEE_CE66_D1CE_4E5B)
}

/// Settings of [`preset`].
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PresetParams {
    pub duration_s: f64,
    /// Output frame rate; None = the scene's.
    pub fps: Option<f64>,
    pub seed: u64,
    /// Scales the number of vehicles (1 = the preset's usual density).
    pub density: f64,
}

impl Default for PresetParams {
    fn default() -> Self {
        Self {
            duration_s: 10.0,
            fps: None,
            seed: 1,
            density: 1.0,
        }
    }
}

/// Longest scenario a preset builds, in seconds.
pub const MAX_PRESET_DURATION_S: f64 = 3600.0;
/// Largest preset density: vehicles enter about every `2 / density` seconds
/// per lane, so the instance count grows with duration × density.
pub const MAX_PRESET_DENSITY: f64 = 100.0;

impl PresetParams {
    /// Check the ranges [`preset`] needs to build a bounded scenario.
    pub fn validate(&self) -> Result<(), TrafficError> {
        if !(self.duration_s.is_finite()
            && self.duration_s > 0.0
            && self.duration_s <= MAX_PRESET_DURATION_S)
        {
            return Err(TrafficError::invalid(
                "duration_s",
                format!("a number of seconds in (0, {MAX_PRESET_DURATION_S}]"),
                self.duration_s,
            ));
        }
        if !(self.density.is_finite() && self.density > 0.0 && self.density <= MAX_PRESET_DENSITY) {
            return Err(TrafficError::invalid(
                "density",
                format!("a number in (0, {MAX_PRESET_DENSITY}]"),
                self.density,
            ));
        }
        if let Some(fps) = self.fps {
            if !(fps.is_finite() && fps > 0.0 && fps <= 240.0) {
                return Err(TrafficError::invalid(
                    "fps",
                    "a frame rate in (0, 240]",
                    fps,
                ));
            }
        }
        Ok(())
    }
}

/// Names accepted by [`preset`].
pub const PRESETS: [&str; 4] = ["normal", "jam", "sudden_stop", "reverse"];

/// Build one of the thesis' scenarios (`normal`, `jam`, `sudden_stop`, `reverse`) from a scene.
pub fn preset(scene: &Scene, name: &str, p: &PresetParams) -> Result<Scenario, TrafficError> {
    if !PRESETS.contains(&name) {
        return Err(TrafficError::invalid(
            "preset",
            format!("one of {PRESETS:?}"),
            format!("{name:?}"),
        ));
    }
    p.validate()?;
    if scene.vehicles.is_empty() {
        return Err(TrafficError::invalid(
            "scene.vehicles",
            "at least one analysed vehicle",
            0,
        ));
    }
    let fps = p.fps.unwrap_or(scene.fps);
    let mut rng = rng(p.seed
        ^ name
            .bytes()
            .fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(b as u64)));
    let lanes = scene.road.lanes.max(1);
    let by_lane: Vec<Vec<&str>> = (0..lanes)
        .map(|l| {
            scene
                .vehicles
                .iter()
                .filter(|v| v.lane == l)
                .map(|v| v.id.as_str())
                .collect()
        })
        .collect();
    let used: Vec<usize> = (0..lanes).filter(|l| !by_lane[*l].is_empty()).collect();
    // The lane with the most models hosts the special vehicle.
    let special_lane = used
        .iter()
        .copied()
        .max_by_key(|l| (by_lane[*l].len(), usize::MAX - l))
        .unwrap_or(0);
    let mut instances = Vec::new();
    let headway = |name: &str| match name {
        "jam" => (1.0, 1.6),
        _ => (2.0, 4.0),
    };
    let (h0, h1) = headway(name);
    for &lane in &used {
        let models = &by_lane[lane];
        let mut t = rng.range(0.0, 1.0);
        let mut k = 0usize;
        if name == "reverse" && lane == special_lane {
            let mut profile = SpeedProfile::constant(1.0);
            profile.phases = vec![
                Phase {
                    target: 1.0,
                    ramp_s: 0.0,
                    until: PhaseEnd::Fraction(0.6),
                },
                Phase {
                    target: 0.0,
                    ramp_s: 0.8,
                    until: PhaseEnd::Seconds(1.5),
                },
                Phase {
                    target: -0.6,
                    ramp_s: 0.8,
                    until: PhaseEnd::Seconds(2.5),
                },
                Phase {
                    target: 0.0,
                    ramp_s: 0.8,
                    until: PhaseEnd::Seconds(1.5),
                },
                Phase {
                    target: 1.0,
                    ramp_s: 1.5,
                    until: PhaseEnd::Forever,
                },
            ];
            instances.push(VehicleInstance {
                vehicle: models[rng.next_u64() as usize % models.len()].to_string(),
                entry_s: t,
                profile,
                start_fraction: 0.0,
            });
            continue;
        }
        while t < p.duration_s - 0.5 {
            let vehicle = models[rng.next_u64() as usize % models.len()].to_string();
            let profile = match name {
                "jam" if k == 0 => {
                    SpeedProfile::stop_and_go(0.9, 0.7, 1.5, p.duration_s * 0.5, 3.0)
                }
                "jam" => SpeedProfile::constant(rng.range(0.8, 1.0)),
                "sudden_stop" if lane == special_lane && k == 0 => {
                    SpeedProfile::stop_and_go(1.0, 0.45, 0.6, 3.0, 2.0)
                }
                _ => SpeedProfile::constant(rng.range(0.9, 1.1)),
            };
            instances.push(VehicleInstance {
                vehicle,
                entry_s: t,
                profile,
                start_fraction: 0.0,
            });
            t += rng.range(h0, h1) / p.density;
            k += 1;
        }
    }
    Ok(Scenario {
        duration_s: p.duration_s,
        fps,
        instances,
        seed: p.seed,
        allow_overlap: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_options_that_would_build_an_unbounded_scenario_are_refused() {
        // Before: density 1e300 made `t += headway / density` a no-op, so the
        // instance loop pushed until memory ran out; duration 1e300 likewise.
        for (duration_s, density) in [(1e300, 1.0), (10.0, 1e300), (3601.0, 1.0), (10.0, 0.0)] {
            let p = PresetParams {
                duration_s,
                density,
                ..PresetParams::default()
            };
            assert!(p.validate().is_err(), "{duration_s} {density}");
        }
        let p = PresetParams {
            fps: Some(f64::MAX),
            ..PresetParams::default()
        };
        assert!(p.validate().is_err());
        PresetParams::default().validate().unwrap();
    }

    #[test]
    fn a_stop_and_go_profile_decelerates_holds_and_resumes() {
        let p = SpeedProfile::stop_and_go(1.0, 0.5, 1.0, 2.0, 1.0);
        let mut s = ProfileState::new(&p);
        let dt = 0.1;
        assert_eq!(s.step(&p, 0.2, dt), 1.0);
        let mut f = 0.0;
        for _ in 0..5 {
            f = s.step(&p, 0.5, dt);
        }
        assert!(f > 0.4 && f < 0.7, "{f}");
        for _ in 0..10 {
            f = s.step(&p, 0.5, dt);
        }
        assert_eq!(f, 0.0);
        for _ in 0..30 {
            f = s.step(&p, 0.5, dt);
        }
        assert!((f - 1.0).abs() < 1e-9, "{f}");
    }

    #[test]
    fn the_rng_is_reproducible_from_its_seed() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = rng(5);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = rng(5);
                move |_| r.next_u64()
            })
            .collect();
        assert_eq!(a, b);
    }
}
