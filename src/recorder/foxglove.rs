//! The Foxglove well-known JSON messages the recorder writes (`foxglove.SceneUpdate`,
//! `foxglove.Log`, `foxglove.FrameTransforms`), their JSON schemas, and the drawing of a
//! [`Plan`] as a 3-D scene.
//!
//! Field names and types follow Foxglove's generated JSON schemas
//! (github.com/foxglove/foxglove-sdk, `schemas/jsonschema/{SceneUpdate,SceneEntity,
//! CubePrimitive,CylinderPrimitive,LinePrimitive,Log,FrameTransforms}.json`). Those schemas list
//! every field as required, so every field is always written, empty arrays included: Foxglove
//! rejects a message that lacks one. Units are SI (metres, radians), Z up, frame `world`.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::planner::Plan;

/// Schema names Foxglove recognizes (it keys its panels on these, not on the schema text).
pub const SCENE_UPDATE_SCHEMA_NAME: &str = "foxglove.SceneUpdate";
pub const LOG_SCHEMA_NAME: &str = "foxglove.Log";
pub const FRAME_TRANSFORMS_SCHEMA_NAME: &str = "foxglove.FrameTransforms";

/// The fixed frame everything is drawn in (the same as `mocap::record::WORLD_FRAME_ID`).
pub const WORLD: &str = mocap::record::WORLD_FRAME_ID;

/// `foxglove.LineType`.
pub const LINE_STRIP: u8 = 0;
pub const LINE_LOOP: u8 = 1;
pub const LINE_LIST: u8 = 2;

/// `foxglove.SceneEntityDeletionType::ALL`: delete every entity on the topic.
pub const DELETE_ALL: u8 = 1;

/// A `time` (also used for `duration`, whose fields are the same): seconds and nanoseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn to_ns(self) -> u64 {
        self.sec
            .saturating_mul(1_000_000_000)
            .saturating_add(u64::from(self.nsec))
    }
}

/// `foxglove.Vector3` and `foxglove.Point3` (same fields).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }

    pub fn from_array(v: [f64; 3]) -> Self {
        Self::new(v[0], v[1], v[2])
    }

    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

/// `foxglove.Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

/// `foxglove.Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    pub fn at(position: Vector3) -> Self {
        Self {
            position,
            orientation: Quaternion::IDENTITY,
        }
    }
}

/// `foxglove.Color`, components 0..=1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

impl Color {
    pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Self {
        Self { r, g, b, a }
    }
}

/// `foxglove.CubePrimitive`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CubePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

/// `foxglove.CylinderPrimitive`: flat faces perpendicular to z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CylinderPrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub bottom_scale: f64,
    pub top_scale: f64,
    pub color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinePrimitive {
    /// `foxglove.LineType`: [`LINE_STRIP`], [`LINE_LOOP`] or [`LINE_LIST`].
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Vector3>,
    pub color: Color,
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

/// `foxglove.KeyValuePair`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// `foxglove.SceneEntity`. The primitive kinds the recorder never draws (arrows, spheres,
/// triangles, texts, models) are kept as raw JSON so that they are written (as `[]`) and read
/// back without a type for each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    /// Zero: the entity stays until replaced or deleted.
    pub lifetime: Time,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<Value>,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Vec<Value>,
    pub cylinders: Vec<CylinderPrimitive>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<Value>,
    pub texts: Vec<Value>,
    pub models: Vec<Value>,
}

impl SceneEntity {
    fn new(t_ns: u64, id: String) -> Self {
        Self {
            timestamp: Time::from_ns(t_ns),
            frame_id: WORLD.to_owned(),
            id,
            lifetime: Time::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// `foxglove.SceneEntityDeletion`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SceneEntityDeletion {
    pub timestamp: Time,
    /// `foxglove.SceneEntityDeletionType`: 0 = matching id, 1 = all.
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: String,
}

/// `foxglove.SceneUpdate`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    pub deletions: Vec<SceneEntityDeletion>,
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.Log`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Log {
    pub timestamp: Time,
    /// `foxglove.LogLevel`: 1 debug … 5 fatal (0 unknown).
    pub level: u8,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

/// `foxglove.FrameTransform`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

// Colours: obstacles dark red, corridors faint, one hue per drone for its path and trajectory.
const OBSTACLE: Color = Color::rgba(0.55, 0.12, 0.10, 0.8);
const BOUNDARY: Color = Color::rgba(0.6, 0.6, 0.6, 1.0);
const CENTER: Color = Color::rgba(1.0, 1.0, 1.0, 0.9);
const PALETTE: [(f64, f64, f64); 8] = [
    (0.12, 0.47, 0.71),
    (1.00, 0.50, 0.05),
    (0.17, 0.63, 0.17),
    (0.84, 0.15, 0.16),
    (0.58, 0.40, 0.74),
    (0.55, 0.34, 0.29),
    (0.89, 0.47, 0.76),
    (0.09, 0.75, 0.81),
];

fn drone_color(index: usize, alpha: f64) -> Color {
    let (r, g, b) = PALETTE[index % PALETTE.len()];
    Color::rgba(r, g, b, alpha)
}

fn line(kind: u8, points: Vec<Vector3>, thickness: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind,
        pose: Pose::at(Vector3::default()),
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// How tall obstacles are drawn: from the floor to twice the flight altitude (at least 0.5 m),
/// so the flight level cuts them half way up.
pub fn obstacle_height(altitude: f64) -> f64 {
    (2.0 * altitude).max(0.5)
}

/// The plan as a scene: a deletion of the previous plan's entities (a re-plan replaces it), then
///
/// - `map`: the map boundary (line loop on the floor), circles as cylinders and rectangles as
///   cubes, floor to [`obstacle_height`];
/// - `center`: the formation center's path (line strip at `altitude`);
/// - `drone/<id>/path`, `drone/<id>/trajectory`: line strips at `altitude`;
/// - `drone/<id>/corridors`: each safe corridor's outline at `altitude` (a line list, four
///   segments per box).
pub fn plan_scene(t_ns: u64, plan: &Plan, altitude: f64) -> SceneUpdate {
    let z = altitude;
    let h = obstacle_height(altitude);
    let mut entities = Vec::with_capacity(2 + 3 * plan.drones.len());

    let mut map = SceneEntity::new(t_ns, "map".to_owned());
    let (w, d) = (plan.map.width, plan.map.height);
    map.lines.push(line(
        LINE_LOOP,
        vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(w, 0.0, 0.0),
            Vector3::new(w, d, 0.0),
            Vector3::new(0.0, d, 0.0),
        ],
        0.02,
        BOUNDARY,
    ));
    for c in &plan.map.circles {
        map.cylinders.push(CylinderPrimitive {
            pose: Pose::at(Vector3::new(c.center[0], c.center[1], h / 2.0)),
            size: Vector3::new(2.0 * c.radius, 2.0 * c.radius, h),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: OBSTACLE,
        });
    }
    for r in &plan.map.rects {
        map.cubes.push(CubePrimitive {
            pose: Pose::at(Vector3::new(
                (r.min[0] + r.max[0]) / 2.0,
                (r.min[1] + r.max[1]) / 2.0,
                h / 2.0,
            )),
            size: Vector3::new(r.max[0] - r.min[0], r.max[1] - r.min[1], h),
            color: OBSTACLE,
        });
    }
    entities.push(map);

    let mut center = SceneEntity::new(t_ns, "center".to_owned());
    center.lines.push(line(
        LINE_STRIP,
        plan.center
            .iter()
            .map(|c| Vector3::new(c.x, c.y, z))
            .collect(),
        0.02,
        CENTER,
    ));
    entities.push(center);

    for (i, drone) in plan.drones.iter().enumerate() {
        let mut path = SceneEntity::new(t_ns, format!("drone/{}/path", drone.id));
        path.lines.push(line(
            LINE_STRIP,
            drone
                .path
                .iter()
                .map(|p| Vector3::new(p[0], p[1], z))
                .collect(),
            0.015,
            drone_color(i, 0.6),
        ));
        entities.push(path);

        if !drone.trajectory.is_empty() {
            let mut traj = SceneEntity::new(t_ns, format!("drone/{}/trajectory", drone.id));
            traj.lines.push(line(
                LINE_STRIP,
                drone
                    .trajectory
                    .iter()
                    .map(|s| Vector3::new(s.p[0], s.p[1], z))
                    .collect(),
                0.03,
                drone_color(i, 1.0),
            ));
            entities.push(traj);
        }

        let mut corridors = SceneEntity::new(t_ns, format!("drone/{}/corridors", drone.id));
        let mut points = Vec::with_capacity(8 * drone.corridors.len());
        for b in &drone.corridors {
            let corners = [
                Vector3::new(b.min.x, b.min.y, z),
                Vector3::new(b.max.x, b.min.y, z),
                Vector3::new(b.max.x, b.max.y, z),
                Vector3::new(b.min.x, b.max.y, z),
            ];
            for k in 0..4 {
                points.push(corners[k]);
                points.push(corners[(k + 1) % 4]);
            }
        }
        corridors
            .lines
            .push(line(LINE_LIST, points, 0.005, drone_color(i, 0.25)));
        entities.push(corridors);
    }

    SceneUpdate {
        deletions: vec![SceneEntityDeletion {
            timestamp: Time::from_ns(t_ns),
            kind: DELETE_ALL,
            id: String::new(),
        }],
        entities,
    }
}

// ---- JSON schemas written into the file -------------------------------------------------
//
// Built from shared pieces rather than pasted: Foxglove keys on the schema *name*; the text is
// there so that other tools can validate. Every object lists all its fields as required, as
// Foxglove's generated schemas do.

fn object(title: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({ "title": title, "type": "object", "properties": properties, "required": required })
}

fn time_schema(title: &str) -> Value {
    json!({
        "type": "object", "title": title,
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
        },
        "required": ["sec", "nsec"]
    })
}

fn numbers(title: &str, fields: &[&str]) -> Value {
    let props: serde_json::Map<String, Value> = fields
        .iter()
        .map(|f| ((*f).to_owned(), json!({ "type": "number" })))
        .collect();
    object(title, Value::Object(props))
}

fn vector3() -> Value {
    numbers("foxglove.Vector3", &["x", "y", "z"])
}

fn quaternion() -> Value {
    numbers("foxglove.Quaternion", &["x", "y", "z", "w"])
}

fn color() -> Value {
    numbers("foxglove.Color", &["r", "g", "b", "a"])
}

fn pose() -> Value {
    object(
        "foxglove.Pose",
        json!({ "position": vector3(), "orientation": quaternion() }),
    )
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn enumeration(title: &str, values: &[(&str, u8)]) -> Value {
    let one_of: Vec<Value> = values
        .iter()
        .map(|(name, v)| json!({ "title": name, "const": v }))
        .collect();
    json!({ "title": title, "oneOf": one_of })
}

/// The JSON schema of `foxglove.SceneUpdate`, restricted to the primitives the recorder draws
/// (the others are declared as arrays of objects).
pub fn scene_update_schema() -> String {
    let any_objects = array(json!({ "type": "object" }));
    let cube = object(
        "foxglove.CubePrimitive",
        json!({ "pose": pose(), "size": vector3(), "color": color() }),
    );
    let cylinder = object(
        "foxglove.CylinderPrimitive",
        json!({
            "pose": pose(), "size": vector3(),
            "bottom_scale": { "type": "number" }, "top_scale": { "type": "number" },
            "color": color()
        }),
    );
    let line = object(
        "foxglove.LinePrimitive",
        json!({
            "type": enumeration("foxglove.LineType", &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)]),
            "pose": pose(),
            "thickness": { "type": "number" },
            "scale_invariant": { "type": "boolean" },
            "points": array(numbers("foxglove.Point3", &["x", "y", "z"])),
            "color": color(),
            "colors": array(color()),
            "indices": array(json!({ "type": "integer", "minimum": 0 }))
        }),
    );
    let entity = object(
        "foxglove.SceneEntity",
        json!({
            "timestamp": time_schema("time"),
            "frame_id": { "type": "string" },
            "id": { "type": "string" },
            "lifetime": time_schema("duration"),
            "frame_locked": { "type": "boolean" },
            "metadata": array(object("foxglove.KeyValuePair", json!({ "key": { "type": "string" }, "value": { "type": "string" } }))),
            "arrows": any_objects,
            "cubes": array(cube),
            "spheres": any_objects,
            "cylinders": array(cylinder),
            "lines": array(line),
            "triangles": any_objects,
            "texts": any_objects,
            "models": any_objects
        }),
    );
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        json!({
            "timestamp": time_schema("time"),
            "type": enumeration("foxglove.SceneEntityDeletionType", &[("MATCHING_ID", 0), ("ALL", 1)]),
            "id": { "type": "string" }
        }),
    );
    object(
        SCENE_UPDATE_SCHEMA_NAME,
        json!({ "deletions": array(deletion), "entities": array(entity) }),
    )
    .to_string()
}

/// The JSON schema of `foxglove.Log`.
pub fn log_schema() -> String {
    object(
        LOG_SCHEMA_NAME,
        json!({
            "timestamp": time_schema("time"),
            "level": enumeration("foxglove.LogLevel", &[("UNKNOWN", 0), ("DEBUG", 1), ("INFO", 2), ("WARNING", 3), ("ERROR", 4), ("FATAL", 5)]),
            "message": { "type": "string" },
            "name": { "type": "string" },
            "file": { "type": "string" },
            "line": { "type": "integer", "minimum": 0 }
        }),
    )
    .to_string()
}

/// The JSON schema of `foxglove.FrameTransforms`.
pub fn frame_transforms_schema() -> String {
    let transform = object(
        "foxglove.FrameTransform",
        json!({
            "timestamp": time_schema("time"),
            "parent_frame_id": { "type": "string" },
            "child_frame_id": { "type": "string" },
            "translation": vector3(),
            "rotation": quaternion()
        }),
    );
    object(
        FRAME_TRANSFORMS_SCHEMA_NAME,
        json!({ "transforms": array(transform) }),
    )
    .to_string()
}

/// The JSON schema of an object of our own with the given properties (all required).
pub(crate) fn own_schema(title: &str, description: &str, properties: Value) -> String {
    let mut schema = object(title, properties);
    if let Some(m) = schema.as_object_mut() {
        m.insert(
            "description".to_owned(),
            Value::String(description.to_owned()),
        );
    }
    schema.to_string()
}

pub(crate) fn time_property() -> Value {
    time_schema("time")
}

pub(crate) fn vector3_property() -> Value {
    vector3()
}
