//! The scenario format: map, formation, drones and planner parameters, read from TOML (or JSON
//! of the same shape). Lengths in metres, angles in radians, time in seconds.
//!
//! The keys documented here are stable; more may come. Loading and validation (which name the
//! file, field or drone at fault) live beside the types.

use serde::{Deserialize, Serialize};

/// A whole scenario: what the planner needs to plan one formation flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub map: MapSpec,
    pub formation: FormationSpec,
    pub drones: Vec<DroneSpec>,
    #[serde(default)]
    pub planner: PlannerParams,
}

/// The planar map: a `width` × `height` rectangle from the origin, with exact obstacle shapes
/// that the planner rasterizes at `resolution`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    pub width: f64,
    pub height: f64,
    pub resolution: f64,
    #[serde(default)]
    pub circles: Vec<Circle>,
    #[serde(default)]
    pub rects: Vec<RectObstacle>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    pub center: [f64; 2],
    pub radius: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RectObstacle {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

/// The reference formation F_i^r (the paper's eq. 2): UAV i relative to UAV 1, as the
/// formation stands at heading `start_heading` (ω_s); it turns to `goal_heading` (ω_g).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationSpec {
    pub shape: Vec<[f64; 2]>,
    pub start_heading: f64,
    pub goal_heading: f64,
}

/// One UAV, in formation order (the i-th drone takes the i-th shape point).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneSpec {
    pub id: u32,
    pub start: [f64; 2],
    pub goal: [f64; 2],
}

/// Planner parameters; the defaults are the paper's section 5.1 values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerParams {
    /// Δt between trajectory samples, s.
    pub dt: f64,
    /// R_safe, the minimum distance between two UAVs, m.
    pub r_safe: f64,
    /// Per-axis acceleration bound: a_min = −a_max < a < a_max, m/s².
    pub a_max: f64,
    /// Corridor clearance from the exact obstacles, m.
    pub safe_distance: f64,
    pub weights: Weights,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            dt: 0.2,
            r_safe: 0.4,
            a_max: 3.0,
            safe_distance: 0.4,
            weights: Weights::default(),
        }
    }
}

/// Cost weights: P, Q (13a), β1, β2 (10), γ1, γ2 (12), α1, α2 (swarm-A*).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Weights {
    pub p: f64,
    pub q: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub gamma1: f64,
    pub gamma2: f64,
    pub alpha1: f64,
    pub alpha2: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            p: 1.0,
            q: 1.0,
            beta1: 1.0,
            beta2: 1.0,
            gamma1: 20.0,
            gamma2: 1.0,
            alpha1: 1.0,
            alpha2: 2.5,
        }
    }
}
