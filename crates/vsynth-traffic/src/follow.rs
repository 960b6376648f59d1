//! Placing vehicles on their lanes over time: each instance advances its
//! model time by its speed profile, and a car-following model (the
//! Intelligent Driver Model, with a hard minimum gap and a maximal
//! deceleration) makes followers brake for slower or stopped leaders unless
//! the scenario explicitly allows overlap. Distances are road metres from
//! [`Road::distance_at_row`] of the vehicle's front row.

use serde::{Deserialize, Serialize};

use crate::model::VehicleModel;
use crate::scenario::{ProfileState, Scenario};
use crate::scene::Road;

/// Car-following parameters (IDM).
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FollowParams {
    /// Maximal acceleration a (m/s²).
    pub max_accel: f64,
    /// Comfortable deceleration b (m/s²).
    pub comfort_decel: f64,
    /// Hard limit on braking (m/s²) except where needed to keep `min_gap_m`.
    pub max_decel: f64,
    /// Jam distance s0 (m): the gap kept to a stopped leader.
    pub min_gap_m: f64,
    /// Desired time headway T (s).
    pub headway_s: f64,
    /// Vehicle length over mask width, to estimate lengths from the image.
    pub length_over_width: f64,
}

impl Default for FollowParams {
    fn default() -> Self {
        Self {
            max_accel: 1.5,
            comfort_decel: 2.5,
            max_decel: 8.0,
            min_gap_m: 2.0,
            headway_s: 1.0,
            length_over_width: 2.4,
        }
    }
}

/// State of one instance in one output frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentState {
    pub instance: usize,
    pub vehicle: usize,
    pub lane: usize,
    /// Model time (source frame, fractional).
    pub tau: f64,
    /// Distance of the front from the camera (m).
    pub distance_m: f64,
    pub length_m: f64,
    /// Speed toward the camera (m/s; negative = backwards).
    pub speed_mps: f64,
}

struct Agent {
    vehicle: usize,
    lane: usize,
    tau: f64,
    v: f64,
    state: ProfileState,
    phase: u8, // 0 waiting, 1 active, 2 done
}

/// Per-model road tables.
struct ModelRoad {
    length_m: f64,
}

fn distance(m: &VehicleModel, road: &Road, tau: f64) -> f64 {
    road.distance_at_row(m.front_row_at(tau))
}

/// Metres per model frame at `tau`.
fn metres_per_frame(m: &VehicleModel, road: &Road, tau: f64) -> f64 {
    (distance(m, road, tau - 0.5) - distance(m, road, tau + 0.5))
        .abs()
        .max(1e-4)
}

/// The car-following simulation over a scenario.
pub struct Simulation<'a> {
    models: &'a [VehicleModel],
    road: &'a Road,
    scenario: &'a Scenario,
    params: FollowParams,
    src_fps: f64,
    agents: Vec<Agent>,
    info: Vec<ModelRoad>,
    frame: u64,
}

impl<'a> Simulation<'a> {
    /// `vehicle_of[i]` is the model index of instance `i`; `src_fps` the source frame rate.
    pub fn new(
        models: &'a [VehicleModel],
        road: &'a Road,
        scenario: &'a Scenario,
        vehicle_of: &[usize],
        params: &FollowParams,
        src_fps: f64,
    ) -> Self {
        let info = models
            .iter()
            .map(|m| {
                let mid = (m.first_frame + m.last_frame) as f64 / 2.0;
                let w_px = VehicleModel::table_at(&m.mask_width, m.first_frame, mid);
                let d = distance(m, road, mid);
                ModelRoad {
                    length_m: (params.length_over_width * w_px * d / road.focal_px)
                        .clamp(1.0, 30.0),
                }
            })
            .collect();
        let agents = scenario
            .instances
            .iter()
            .zip(vehicle_of)
            .map(|(inst, &v)| {
                let m = &models[v];
                Agent {
                    vehicle: v,
                    lane: m.lane,
                    tau: m.first_frame as f64
                        + inst.start_fraction * (m.last_frame - m.first_frame) as f64,
                    v: 0.0,
                    state: ProfileState::new(&inst.profile),
                    phase: 0,
                }
            })
            .collect();
        Self {
            models,
            road,
            scenario,
            params: params.clone(),
            src_fps,
            agents,
            info,
            frame: 0,
        }
    }

    fn dist(&self, a: &Agent) -> f64 {
        distance(&self.models[a.vehicle], self.road, a.tau)
    }

    /// Advance one output frame; returns the active instances.
    pub fn step(&mut self) -> Vec<AgentState> {
        let dt = 1.0 / self.scenario.fps;
        let now = self.frame as f64 * dt;
        let p = self.params.clone();
        let overlap = self.scenario.allow_overlap;
        // Entries.
        for i in 0..self.agents.len() {
            if self.agents[i].phase != 0 || self.scenario.instances[i].entry_s > now + 1e-9 {
                continue;
            }
            let a = &self.agents[i];
            let d_entry = self.dist(a);
            let blocked = !overlap
                && self.agents.iter().enumerate().any(|(j, b)| {
                    j != i && b.phase == 1 && b.lane == a.lane && {
                        let db = self.dist(b);
                        // The newcomer's body would come too close to an existing vehicle.
                        let lb = self.info[b.vehicle].length_m;
                        let la = self.info[a.vehicle].length_m;
                        (d_entry - (db + lb) < p.min_gap_m && d_entry + la > db - p.min_gap_m)
                            || (db - (d_entry + la)).abs() < p.min_gap_m
                    }
                });
            if !blocked {
                let m = &self.models[self.agents[i].vehicle];
                let g = metres_per_frame(m, self.road, self.agents[i].tau) * self.src_fps;
                let prof = &self.scenario.instances[i].profile;
                self.agents[i].v = prof.initial * g;
                self.agents[i].phase = 1;
            }
        }
        // Leaders first: sort the active agents of each lane by distance (nearest first).
        let mut order: Vec<usize> = (0..self.agents.len())
            .filter(|&i| self.agents[i].phase == 1)
            .collect();
        let d: Vec<f64> = self.agents.iter().map(|a| self.dist(a)).collect();
        order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
        let mut pos = d.clone();
        for (oi, &i) in order.iter().enumerate() {
            let m = &self.models[self.agents[i].vehicle];
            let span = (m.last_frame - m.first_frame).max(1) as f64;
            let frac = (self.agents[i].tau - m.first_frame as f64) / span;
            let prof = &self.scenario.instances[i].profile;
            let factor = self.agents[i].state.step(prof, frac, dt);
            let mpf = metres_per_frame(m, self.road, self.agents[i].tau);
            let g = mpf * self.src_fps;
            let v_des = factor * g;
            let lane = self.agents[i].lane;
            let len = self.info[self.agents[i].vehicle].length_m;
            let me = pos[i];
            // Leader: the nearest vehicle in front (smaller distance) on the same lane.
            let leader = order[..oi]
                .iter()
                .rev()
                .copied()
                .find(|&j| self.agents[j].lane == lane && pos[j] <= me);
            let follower = order[oi + 1..]
                .iter()
                .copied()
                .find(|&j| self.agents[j].lane == lane && pos[j] >= me);
            let mut v = self.agents[i].v;
            if overlap {
                v = v_des;
            } else if v_des >= 0.0 {
                let v0 = v_des.max(0.1);
                let mut acc = p.max_accel * (1.0 - (v.max(0.0) / v0).powi(4));
                let mut max_adv = f64::INFINITY;
                if let Some(j) = leader {
                    let gap = (me - pos[j] - self.info[self.agents[j].vehicle].length_m).max(0.01);
                    let vl = self.agents[j].v;
                    let s_star = p.min_gap_m
                        + (v * p.headway_s
                            + v * (v - vl) / (2.0 * (p.max_accel * p.comfort_decel).sqrt()))
                        .max(0.0);
                    acc -= p.max_accel * (s_star / gap).powi(2);
                    max_adv = (gap - p.min_gap_m * 0.5).max(0.0);
                }
                acc = acc.max(-p.max_decel);
                v = (v + acc * dt).min(v_des).max(0.0);
                if v * dt > max_adv {
                    v = max_adv / dt;
                }
            } else {
                v = v_des;
                if let Some(j) = follower {
                    let gap = pos[j] - me - len;
                    let max_back = (gap - p.min_gap_m * 0.5).max(0.0);
                    if -v * dt > max_back {
                        v = -max_back / dt;
                    }
                }
            }
            let a = &mut self.agents[i];
            a.v = v;
            a.tau += v / mpf * dt;
            pos[i] = distance(m, self.road, a.tau);
            if a.tau > m.last_frame as f64 || a.tau < m.first_frame as f64 - 1e-9 {
                a.phase = 2;
            }
        }
        self.frame += 1;
        self.agents
            .iter()
            .enumerate()
            .filter(|(_, a)| a.phase == 1)
            .map(|(i, a)| AgentState {
                instance: i,
                vehicle: a.vehicle,
                lane: a.lane,
                tau: a.tau,
                distance_m: pos[i],
                length_m: self.info[a.vehicle].length_m,
                speed_mps: a.v,
            })
            .collect()
    }
}
