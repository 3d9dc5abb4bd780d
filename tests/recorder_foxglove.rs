//! Every message on a `foxglove.*` channel of a flight recording has the fields Foxglove's
//! schema requires, with the right JSON types.
//!
//! The field tables below are written from Foxglove's generated JSON schemas
//! (github.com/foxglove/foxglove-sdk, `schemas/jsonschema/`): `SceneEntity.json` (required:
//! timestamp, frame_id, id, lifetime, frame_locked, metadata, arrows, cubes, spheres,
//! cylinders, lines, triangles, texts, models), `CubePrimitive.json` (pose, size, color),
//! `CylinderPrimitive.json` (pose, size, bottom_scale, top_scale, color),
//! `LinePrimitive.json` (type, pose, thickness, scale_invariant, points, color, colors,
//! indices; `type` one of LINE_STRIP 0, LINE_LOOP 1, LINE_LIST 2), `SceneEntityDeletion.json`
//! (timestamp, type 0 MATCHING_ID | 1 ALL, id), `Log.json` (timestamp, level 0..=5, message,
//! name, file, line), `FrameTransforms.json` / `FrameTransform.json` (transforms; timestamp,
//! parent_frame_id, child_frame_id, translation, rotation), `PoseInFrame.json` (timestamp,
//! frame_id, pose). `time`: sec ≥ 0, 0 ≤ nsec ≤ 999 999 999; `duration`: integer sec, same
//! nsec. They are independent of the recorder's own schema text, which is checked against
//! them too.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Cursor;

use formation_gs::planner::geometry::{CenterPose, Rect, Vec2};
use formation_gs::planner::{DronePlan, Plan};
use formation_gs::recorder::foxglove::{frame_transforms_schema, log_schema, scene_update_schema};
use formation_gs::recorder::{EventLevel, FlightRecorder, RecorderOptions, RecordingMeta};
use formation_gs::scenario::{Circle, MapSpec, RectObstacle};
use mocap::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};
use serde_json::Value;

#[derive(Debug)]
enum K {
    Num,
    UInt,
    Bool,
    Str,
    Time,
    Duration,
    /// An integer enum 0..=max.
    Enum(u64),
    Obj(&'static [(&'static str, K)]),
    Arr(&'static K),
    /// An object whose fields these tests do not look into (primitives the recorder never
    /// writes; their arrays must still be present).
    AnyObj,
}

use K::*;

const VECTOR3: &[(&str, K)] = &[("x", Num), ("y", Num), ("z", Num)];
const QUATERNION: &[(&str, K)] = &[("x", Num), ("y", Num), ("z", Num), ("w", Num)];
const POSE: &[(&str, K)] = &[("position", Obj(VECTOR3)), ("orientation", Obj(QUATERNION))];
const COLOR: &[(&str, K)] = &[("r", Num), ("g", Num), ("b", Num), ("a", Num)];
const CUBE: &[(&str, K)] = &[
    ("pose", Obj(POSE)),
    ("size", Obj(VECTOR3)),
    ("color", Obj(COLOR)),
];
const CYLINDER: &[(&str, K)] = &[
    ("pose", Obj(POSE)),
    ("size", Obj(VECTOR3)),
    ("bottom_scale", Num),
    ("top_scale", Num),
    ("color", Obj(COLOR)),
];
const LINE: &[(&str, K)] = &[
    ("type", Enum(2)),
    ("pose", Obj(POSE)),
    ("thickness", Num),
    ("scale_invariant", Bool),
    ("points", Arr(&Obj(VECTOR3))),
    ("color", Obj(COLOR)),
    ("colors", Arr(&Obj(COLOR))),
    ("indices", Arr(&UInt)),
];
const KEY_VALUE: &[(&str, K)] = &[("key", Str), ("value", Str)];
const SCENE_ENTITY: &[(&str, K)] = &[
    ("timestamp", Time),
    ("frame_id", Str),
    ("id", Str),
    ("lifetime", Duration),
    ("frame_locked", Bool),
    ("metadata", Arr(&Obj(KEY_VALUE))),
    ("arrows", Arr(&AnyObj)),
    ("cubes", Arr(&Obj(CUBE))),
    ("spheres", Arr(&AnyObj)),
    ("cylinders", Arr(&Obj(CYLINDER))),
    ("lines", Arr(&Obj(LINE))),
    ("triangles", Arr(&AnyObj)),
    ("texts", Arr(&AnyObj)),
    ("models", Arr(&AnyObj)),
];
const DELETION: &[(&str, K)] = &[("timestamp", Time), ("type", Enum(1)), ("id", Str)];
const SCENE_UPDATE: &[(&str, K)] = &[
    ("deletions", Arr(&Obj(DELETION))),
    ("entities", Arr(&Obj(SCENE_ENTITY))),
];
const LOG: &[(&str, K)] = &[
    ("timestamp", Time),
    ("level", Enum(5)),
    ("message", Str),
    ("name", Str),
    ("file", Str),
    ("line", UInt),
];
const FRAME_TRANSFORM: &[(&str, K)] = &[
    ("timestamp", Time),
    ("parent_frame_id", Str),
    ("child_frame_id", Str),
    ("translation", Obj(VECTOR3)),
    ("rotation", Obj(QUATERNION)),
];
const FRAME_TRANSFORMS: &[(&str, K)] = &[("transforms", Arr(&Obj(FRAME_TRANSFORM)))];
const POSE_IN_FRAME: &[(&str, K)] = &[("timestamp", Time), ("frame_id", Str), ("pose", Obj(POSE))];

fn spec(schema: &str) -> Option<&'static [(&'static str, K)]> {
    Some(match schema {
        "foxglove.SceneUpdate" => SCENE_UPDATE,
        "foxglove.Log" => LOG,
        "foxglove.FrameTransforms" => FRAME_TRANSFORMS,
        "foxglove.PoseInFrame" => POSE_IN_FRAME,
        _ => return None,
    })
}

/// Checks `v` against `k`; the error names the JSON path.
fn check(v: &Value, k: &K, path: &str) -> Result<(), String> {
    let fail = |what: &str| Err(format!("{path}: expected {what}, got {v}"));
    let nsec_ok = |o: &serde_json::Map<String, Value>| {
        o.get("nsec")
            .and_then(Value::as_u64)
            .is_some_and(|n| n <= 999_999_999)
    };
    match k {
        Num => {
            if !v.is_number() {
                return fail("a number");
            }
        }
        UInt => {
            if !v.is_u64() {
                return fail("a non-negative integer");
            }
        }
        Bool => {
            if !v.is_boolean() {
                return fail("a boolean");
            }
        }
        Str => {
            if !v.is_string() {
                return fail("a string");
            }
        }
        Time => match v.as_object() {
            Some(o) if o.get("sec").is_some_and(Value::is_u64) && nsec_ok(o) => {}
            _ => return fail("a time {sec ≥ 0, nsec 0..=999999999}"),
        },
        Duration => match v.as_object() {
            Some(o) if o.get("sec").is_some_and(|s| s.is_i64() || s.is_u64()) && nsec_ok(o) => {}
            _ => return fail("a duration {sec, nsec 0..=999999999}"),
        },
        Enum(max) => {
            if v.as_u64().is_none_or(|n| n > *max) {
                return fail(&format!("an enum value 0..={max}"));
            }
        }
        AnyObj => {
            if !v.is_object() {
                return fail("an object");
            }
        }
        Arr(item) => {
            let Some(a) = v.as_array() else {
                return fail("an array");
            };
            for (i, x) in a.iter().enumerate() {
                check(x, item, &format!("{path}[{i}]"))?;
            }
        }
        Obj(fields) => {
            let Some(o) = v.as_object() else {
                return fail("an object");
            };
            for (name, fk) in *fields {
                let Some(x) = o.get(*name) else {
                    return Err(format!("{path}: required field `{name}` missing"));
                };
                check(x, fk, &format!("{path}.{name}"))?;
            }
        }
    }
    Ok(())
}

const T0: u64 = 1_765_700_000_000_000_000;

fn recording() -> Vec<u8> {
    let plan = Plan {
        scenario: "fox".to_owned(),
        dt: 0.1,
        map: MapSpec {
            width: 5.0,
            height: 3.0,
            resolution: 0.1,
            circles: vec![Circle {
                center: [2.0, 1.5],
                radius: 0.3,
            }],
            rects: vec![RectObstacle {
                min: [3.5, 0.0],
                max: [4.0, 1.0],
            }],
        },
        center: vec![CenterPose {
            x: 0.5,
            y: 1.5,
            heading: 0.0,
        }],
        drones: vec![DronePlan {
            id: 7,
            path: vec![[0.5, 1.0], [1.0, 1.0]],
            corridors: vec![Rect::new(Vec2::new(0.0, 0.5), Vec2::new(1.5, 1.5))],
            trajectory: Vec::new(),
        }],
        timing_ms: BTreeMap::new(),
        metrics: None,
    };
    let mut rec = FlightRecorder::new(
        Cursor::new(Vec::new()),
        &RecordingMeta::new("fox", T0),
        RecorderOptions::default(),
    )
    .unwrap();
    rec.plan(T0, &plan, 1.0).unwrap();
    for level in [
        EventLevel::Debug,
        EventLevel::Info,
        EventLevel::Warning,
        EventLevel::Error,
        EventLevel::Fatal,
    ] {
        rec.event(T0 + 999_999_999, level, Some(7), "x").unwrap();
    }
    rec.event(T0 + 5, EventLevel::Info, None, "ground").unwrap();
    for n in 0..5u64 {
        rec.mocap(&MocapFrame {
            frame_number: n as i32,
            source_timestamp: None,
            received_unix_ns: T0 + n * 10_000_000,
            server_latency: None,
            bodies: vec![
                RigidBodyPose {
                    id: 7,
                    name: Some("cf7".into()),
                    position: Vec3::new(0.5, 1.0, 0.9),
                    orientation: Quat::from_yaw(0.1),
                    tracking_valid: true,
                    mean_error: None,
                },
                RigidBodyPose {
                    id: 8,
                    name: None,
                    position: Vec3::new(0.0, 0.0, 0.0),
                    orientation: Quat::IDENTITY,
                    tracking_valid: n % 2 == 0,
                    mean_error: None,
                },
            ],
        })
        .unwrap();
    }
    rec.finish().unwrap().into_inner()
}

#[test]
fn every_foxglove_message_has_the_required_fields() {
    let bytes = recording();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        assert_eq!(message.channel.message_encoding, "json");
        if !schema.name.starts_with("foxglove.") {
            continue;
        }
        assert_eq!(schema.encoding, "jsonschema");
        let fields = spec(&schema.name)
            .unwrap_or_else(|| panic!("no field table for {} — add one", schema.name));
        let v: Value = serde_json::from_slice(&message.data).unwrap();
        if let Err(e) = check(&v, &Obj(fields), &message.channel.topic) {
            panic!("{} message on {}: {e}", schema.name, message.channel.topic);
        }
        *seen.entry(schema.name.clone()).or_default() += 1;
    }
    // Each kind was there to check: 1 scene, 6 logs, 5 transform messages, 5 + 3 poses.
    assert_eq!(seen.get("foxglove.SceneUpdate"), Some(&1));
    assert_eq!(seen.get("foxglove.Log"), Some(&6));
    assert_eq!(seen.get("foxglove.FrameTransforms"), Some(&5));
    assert_eq!(seen.get("foxglove.PoseInFrame"), Some(&8));
}

#[test]
fn checker_rejects_what_foxglove_would() {
    // A log without `file`, a line type out of range, a negative nsec: each must fail, or the
    // test above proves nothing.
    let log = serde_json::json!({"timestamp": {"sec": 1, "nsec": 0}, "level": 2, "message": "m", "name": "n", "line": 0});
    assert!(
        check(&log, &Obj(LOG), "log")
            .unwrap_err()
            .contains("`file`")
    );
    let mut bad_line = serde_json::json!({
        "type": 3, "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
        "thickness": 0.1, "scale_invariant": false, "points": [], "color": {"r": 1, "g": 1, "b": 1, "a": 1},
        "colors": [], "indices": []
    });
    assert!(check(&bad_line, &Obj(LINE), "line").is_err());
    bad_line["type"] = Value::from(2);
    assert!(check(&bad_line, &Obj(LINE), "line").is_ok());
    let t = serde_json::json!({"sec": 1, "nsec": -1});
    assert!(check(&t, &Time, "t").is_err());
}

/// The `required` lists of a schema object and its nested objects, keyed by title.
fn required_by_title(v: &Value, out: &mut BTreeMap<String, BTreeSet<String>>) {
    match v {
        Value::Object(o) => {
            if let (Some(Value::String(title)), Some(Value::Array(req))) =
                (o.get("title"), o.get("required"))
            {
                let set = req
                    .iter()
                    .filter_map(|r| r.as_str().map(str::to_owned))
                    .collect();
                out.insert(title.clone(), set);
            }
            o.values().for_each(|x| required_by_title(x, out));
        }
        Value::Array(a) => a.iter().for_each(|x| required_by_title(x, out)),
        _ => {}
    }
}

#[test]
fn embedded_schemas_require_what_foxglove_requires() {
    let mut req = BTreeMap::new();
    for text in [
        scene_update_schema(),
        log_schema(),
        frame_transforms_schema(),
    ] {
        let v: Value = serde_json::from_str(&text).unwrap();
        required_by_title(&v, &mut req);
    }
    let names = |fields: &[(&str, K)]| -> BTreeSet<String> {
        fields.iter().map(|(n, _)| (*n).to_owned()).collect()
    };
    for (title, fields) in [
        ("foxglove.SceneUpdate", SCENE_UPDATE),
        ("foxglove.SceneEntity", SCENE_ENTITY),
        ("foxglove.SceneEntityDeletion", DELETION),
        ("foxglove.CubePrimitive", CUBE),
        ("foxglove.CylinderPrimitive", CYLINDER),
        ("foxglove.LinePrimitive", LINE),
        ("foxglove.Pose", POSE),
        ("foxglove.Color", COLOR),
        ("foxglove.Log", LOG),
        ("foxglove.FrameTransforms", FRAME_TRANSFORMS),
        ("foxglove.FrameTransform", FRAME_TRANSFORM),
    ] {
        assert_eq!(req.get(title), Some(&names(fields)), "{title}");
    }
}
