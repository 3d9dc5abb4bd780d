//! The lab and safety settings a flight runs with: where the drones are on the radio and in
//! the mocap, the flight profile (altitude, takeoff and landing), the runtime's rates, the
//! safety limits, and the configured response to each fault. Plain serde data with defaults
//! for every field, loaded from TOML (see `config/lab.toml`) and validated with messages
//! that name the field.

use std::path::Path;

use crazyradio::uri::RadioUri;
use mocap::frame::BodyRef;
use serde::{Deserialize, Serialize};

/// Why a lab config cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// Syntax, unknown keys, wrong types: the TOML parser's message, which names key and line.
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: {field}: {message}")]
    Invalid {
        path: String,
        field: String,
        message: String,
    },
}

/// What the runtime does when a safety check fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    /// Every drone stops following the plan and holds where its setpoint was; after
    /// `limits.hold_timeout_s` with nobody deciding otherwise, all land.
    Hold,
    /// Every drone lands where it is, with the high-level commander.
    LandAll,
    /// Motors off on every drone, now (the supervisor's emergency stop; latches until reboot).
    EmergencyStop,
}

impl std::fmt::Display for Response {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Response::Hold => "hold",
            Response::LandAll => "land all",
            Response::EmergencyStop => "emergency stop",
        })
    }
}

/// One drone of the lab: its plan id, radio URI and mocap rigid body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneConfig {
    /// The drone's id in the scenario and plan.
    pub id: u32,
    /// `radio://dongle/channel/rate/address`; the last address byte is its id in packed
    /// pose broadcasts.
    pub uri: String,
    /// Motive rigid-body name, or `id:N`; `cf<id>` when absent.
    #[serde(default)]
    pub body: Option<String>,
}

/// The vertical part of a flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProfileConfig {
    /// Height at which the planar formation is flown, m.
    pub altitude: f64,
    /// High-level takeoff to `altitude`, s.
    pub takeoff_duration_s: f64,
    /// Hover at the start after takeoff and at the goal before landing, s.
    pub hover_s: f64,
    /// High-level landing to the floor, s.
    pub landing_duration_s: f64,
    /// Heading held by every drone, rad.
    pub yaw: f64,
}

impl Default for ProfileConfig {
    fn default() -> Self {
        Self {
            altitude: 1.0,
            takeoff_duration_s: 2.5,
            hover_s: 1.0,
            landing_duration_s: 2.5,
            yaw: 0.0,
        }
    }
}

/// The runtime's rates and queues.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RatesConfig {
    /// Setpoint and external-pose tick, Hz (the Crazyflie's position loop runs at 100 Hz).
    pub tick_hz: f64,
    /// Rate of the simulated mocap, Hz.
    pub sim_mocap_hz: f64,
    /// Ticks of packets a radio worker may have waiting; when full, the newest tick's
    /// setpoints are dropped (a stale setpoint is worth nothing).
    pub radio_queue: usize,
    /// Period of the `pm.vbat` log block, ms (a multiple of 10).
    pub vbat_period_ms: u64,
}

impl Default for RatesConfig {
    fn default() -> Self {
        Self {
            tick_hz: 100.0,
            sim_mocap_hz: 100.0,
            radio_queue: 4,
            vbat_period_ms: 100,
        }
    }
}

/// An axis-aligned box the drones must stay in, m, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geofence {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Geofence {
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// The safety limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// A drone's rigid body unseen (invalid or absent) for longer than this is lost, s.
    pub tracking_timeout_s: f64,
    /// No ack from a drone for longer than this is link loss, s. Below the firmware's 0.5 s
    /// level-out, so the ground station reacts before the drone does.
    pub link_timeout_s: f64,
    /// Distance between a drone's mocap position and its setpoint beyond which it is off
    /// course, m (checked while the plan is flown or held).
    pub deviation_m: f64,
    /// Battery at rest below this fails preflight, V.
    pub preflight_vbat_v: f64,
    /// Battery in flight (under load) below this for `low_vbat_persist_s` is low, V.
    pub low_vbat_v: f64,
    pub low_vbat_persist_s: f64,
    /// Mocap position farther than this from the plan's start fails preflight, m.
    pub start_tolerance_m: f64,
    /// Preflight gives up after this, s.
    pub preflight_timeout_s: f64,
    /// A hold ends in landing after this, s.
    pub hold_timeout_s: f64,
    /// A drone below this height is landed, m.
    pub landed_height_m: f64,
    /// Extra time after the landing duration for every drone to be down, s.
    pub landing_timeout_s: f64,
    pub geofence: Geofence,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            tracking_timeout_s: 0.1,
            link_timeout_s: 0.25,
            deviation_m: 0.3,
            preflight_vbat_v: 3.7,
            low_vbat_v: 3.3,
            low_vbat_persist_s: 1.0,
            start_tolerance_m: 0.2,
            preflight_timeout_s: 2.0,
            hold_timeout_s: 3.0,
            landed_height_m: 0.05,
            landing_timeout_s: 2.0,
            geofence: Geofence {
                min: [-0.5, -0.5, -0.2],
                max: [8.5, 6.5, 2.0],
            },
        }
    }
}

/// The configured response per detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResponsesConfig {
    pub tracking_loss: Response,
    pub deviation: Response,
    pub geofence: Response,
    pub link_loss: Response,
    pub low_battery: Response,
}

impl Default for ResponsesConfig {
    fn default() -> Self {
        Self {
            tracking_loss: Response::LandAll,
            deviation: Response::LandAll,
            // Leaving the fence means the plan or the drone is wrong in a way landing in
            // place may not fix (over a net, a wall); still, cutting motors at 1 m breaks
            // propellers, so the default lands and the lab can choose the stop.
            geofence: Response::LandAll,
            link_loss: Response::LandAll,
            low_battery: Response::LandAll,
        }
    }
}

/// Everything a flight needs to know about the lab.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabConfig {
    /// The drones; when empty, every plan drone `id` gets
    /// `radio://0/80/2M/E7E7E7E7<id>` and body `cf<id>` (the simulated lab's defaults).
    pub drones: Vec<DroneConfig>,
    pub profile: ProfileConfig,
    pub rates: RatesConfig,
    pub limits: LimitsConfig,
    pub responses: ResponsesConfig,
}

/// A drone as the runtime addresses it, resolved from the config.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedDrone {
    pub id: u32,
    pub uri: RadioUri,
    pub body: BodyRef,
}

impl LabConfig {
    /// Reads and validates a TOML lab config.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: name.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &name)
    }

    /// Parses and validates TOML; `origin` names the source in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: LabConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        config
            .validate()
            .map_err(|(field, message)| ConfigError::Invalid {
                path: origin.to_owned(),
                field,
                message,
            })?;
        Ok(config)
    }

    /// Checks what the types cannot; the error is (field, what is wrong).
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |field: &str, message: &str| Err((field.to_owned(), message.to_owned()));
        let p = &self.profile;
        let positive = [
            ("profile.altitude", p.altitude),
            ("profile.takeoff_duration_s", p.takeoff_duration_s),
            ("profile.landing_duration_s", p.landing_duration_s),
            ("rates.tick_hz", self.rates.tick_hz),
            ("rates.sim_mocap_hz", self.rates.sim_mocap_hz),
            ("limits.tracking_timeout_s", self.limits.tracking_timeout_s),
            ("limits.link_timeout_s", self.limits.link_timeout_s),
            ("limits.deviation_m", self.limits.deviation_m),
            ("limits.start_tolerance_m", self.limits.start_tolerance_m),
            (
                "limits.preflight_timeout_s",
                self.limits.preflight_timeout_s,
            ),
            ("limits.landed_height_m", self.limits.landed_height_m),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, &format!("must be a positive number, got {v}"));
            }
        }
        let non_negative = [
            ("profile.hover_s", p.hover_s),
            ("limits.preflight_vbat_v", self.limits.preflight_vbat_v),
            ("limits.low_vbat_v", self.limits.low_vbat_v),
            ("limits.low_vbat_persist_s", self.limits.low_vbat_persist_s),
            ("limits.hold_timeout_s", self.limits.hold_timeout_s),
            ("limits.landing_timeout_s", self.limits.landing_timeout_s),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, &format!("must be a number ≥ 0, got {v}"));
            }
        }
        if !p.yaw.is_finite() {
            return bad("profile.yaw", "must be finite");
        }
        if !(1.0..=1000.0).contains(&self.rates.tick_hz) {
            return bad("rates.tick_hz", "must be between 1 and 1000 Hz");
        }
        if self.rates.radio_queue == 0 {
            return bad("rates.radio_queue", "must be at least 1");
        }
        let period = self.rates.vbat_period_ms;
        if !(10..=2550).contains(&period) || !period.is_multiple_of(10) {
            return bad(
                "rates.vbat_period_ms",
                "must be a multiple of 10 from 10 to 2550 (the log block's unit is 10 ms)",
            );
        }
        let fence = &self.limits.geofence;
        for k in 0..3 {
            if !(fence.min[k].is_finite()
                && fence.max[k].is_finite()
                && fence.min[k] < fence.max[k])
            {
                return bad(
                    "limits.geofence",
                    "min and max must be finite with min < max on every axis",
                );
            }
        }
        if fence.max[2] < p.altitude {
            return bad(
                "limits.geofence.max",
                "its z is below profile.altitude: every flight would leave the fence",
            );
        }
        for (i, d) in self.drones.iter().enumerate() {
            if let Err(e) = d.uri.parse::<RadioUri>() {
                return Err((format!("drones[{i}].uri"), e.to_string()));
            }
            if let Some(body) = &d.body
                && let Err(e) = body.parse::<BodyRef>()
            {
                return Err((format!("drones[{i}].body"), e.to_string()));
            }
            if self.drones[..i].iter().any(|o| o.id == d.id) {
                return Err((
                    format!("drones[{i}].id"),
                    format!("{} is listed twice", d.id),
                ));
            }
        }
        Ok(())
    }

    /// The lab entries for the plan's drone ids, in that order: from `drones`, or the
    /// defaults when the list is empty. An id the list lacks is an error naming it.
    pub fn resolve(&self, ids: &[u32]) -> Result<Vec<ResolvedDrone>, (String, String)> {
        ids.iter()
            .map(|&id| {
                if self.drones.is_empty() {
                    let byte = u8::try_from(id).map_err(|_| {
                        (
                            "drones".to_owned(),
                            format!("drone id {id} does not fit an address byte: list the drones"),
                        )
                    })?;
                    return Ok(ResolvedDrone {
                        id,
                        uri: RadioUri::new(
                            0,
                            80,
                            crazyradio::uri::DataRate::Rate2M,
                            [0xE7, 0xE7, 0xE7, 0xE7, byte],
                        ),
                        body: BodyRef::Name(format!("cf{id}")),
                    });
                }
                let (i, d) = self
                    .drones
                    .iter()
                    .enumerate()
                    .find(|(_, d)| d.id == id)
                    .ok_or_else(|| {
                        (
                            "drones".to_owned(),
                            format!("the plan flies drone {id}, which the lab does not list"),
                        )
                    })?;
                let uri = d.uri.parse().map_err(|e: crazyradio::uri::UriError| {
                    (format!("drones[{i}].uri"), e.to_string())
                })?;
                let body = match &d.body {
                    Some(b) => b.parse().map_err(|e: mocap::frame::BodyRefError| {
                        (format!("drones[{i}].body"), e.to_string())
                    })?,
                    None => BodyRef::Name(format!("cf{id}")),
                };
                Ok(ResolvedDrone { id, uri, body })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_unknown_or_bad_fields_are_named() {
        assert!(LabConfig::default().validate().is_ok());
        let err = LabConfig::from_toml_str("[limits]\ndeviation_m = -1.0\n", "lab.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("limits.deviation_m"), "{err}");
        let err = LabConfig::from_toml_str("[limits]\ndeviaton_m = 1.0\n", "lab.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("deviaton_m"), "{err}");
        let err = LabConfig::from_toml_str(
            "[[drones]]\nid = 1\nuri = \"radio://0/80/3M/E7E7E7E701\"\n",
            "lab.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("drones[0].uri"), "{err}");
        let err = LabConfig::from_toml_str("[responses]\ngeofence = \"panic\"\n", "lab.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("geofence"), "{err}");
    }

    #[test]
    fn resolve_names_a_missing_drone() {
        let mut config = LabConfig::default();
        let default = config.resolve(&[3]).unwrap();
        assert_eq!(default[0].uri.address[4], 3);
        config.drones.push(DroneConfig {
            id: 1,
            uri: "radio://0/80/2M/E7E7E7E701".into(),
            body: None,
        });
        let (field, message) = config.resolve(&[1, 2]).unwrap_err();
        assert_eq!(field, "drones");
        assert!(message.contains("drone 2"));
    }
}
