//! Foxglove's well-known message types (JSON encoding), checked against the official
//! JSON schemas vendored from the npm package `@foxglove/schemas` 2.1.0 (MIT licence)
//! under `src/record/schemas/`.

use nalgebra::Isometry3;
use serde::Serialize;

pub const FRAME_TRANSFORMS_SCHEMA: &str = include_str!("schemas/foxglove.FrameTransforms.json");
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("schemas/foxglove.SceneUpdate.json");
pub const LOG_SCHEMA: &str = include_str!("schemas/foxglove.Log.json");
pub const POSES_IN_FRAME_SCHEMA: &str = include_str!("schemas/foxglove.PosesInFrame.json");

/// Simulated time, {sec, nsec}.
#[derive(Debug, Clone, Copy, Serialize, schemars::JsonSchema, PartialEq)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    /// From simulated seconds; rounded to the nanosecond.
    pub fn from_secs(t: f64) -> Time {
        let ns = Time::nanos(t);
        Time {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn nanos(t: f64) -> u64 {
        (t.max(0.0) * 1e9).round() as u64
    }
}

/// Rounds to 1e-7 (0.1 µm, 0.1 µrad, 0.1 µN): far below what the simulation resolves, and
/// it keeps the JSON short (f32 physics values printed as f64 carry ~17 noisy digits).
pub fn q7(x: f64) -> f64 {
    (x * 1e7).round() / 1e7
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl From<&Isometry3<f64>> for Pose {
    fn from(p: &Isometry3<f64>) -> Pose {
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        Pose {
            position: Vector3 {
                x: q7(t.x),
                y: q7(t.y),
                z: q7(t.z),
            },
            orientation: Quaternion {
                x: q7(q.i),
                y: q7(q.j),
                z: q7(q.k),
                w: q7(q.w),
            },
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl FrameTransform {
    pub fn new(timestamp: Time, parent: &str, child: &str, p: &Isometry3<f64>) -> FrameTransform {
        let pose = Pose::from(p);
        FrameTransform {
            timestamp,
            parent_frame_id: parent.into(),
            child_frame_id: child.into(),
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CubePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

pub type SpherePrimitive = CubePrimitive;

#[derive(Debug, Clone, Serialize)]
pub struct CylinderPrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub bottom_scale: f64,
    pub top_scale: f64,
    pub color: Color,
}

#[derive(Debug, Clone, Serialize)]
pub struct LinePrimitive {
    /// 0 line strip, 1 line loop, 2 line list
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

#[derive(Debug, Clone, Serialize)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// A duration {sec, nsec}; zero: forever.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Duration {
    pub sec: i32,
    pub nsec: u32,
}

/// Every field is required by the official schema, the empty arrays included.
#[derive(Debug, Clone, Serialize)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<serde_json::Value>,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Vec<SpherePrimitive>,
    pub cylinders: Vec<CylinderPrimitive>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<serde_json::Value>,
    pub texts: Vec<serde_json::Value>,
    pub models: Vec<serde_json::Value>,
}

impl SceneEntity {
    pub fn new(timestamp: Time, frame_id: &str, id: &str, frame_locked: bool) -> SceneEntity {
        SceneEntity {
            timestamp,
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked,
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

#[derive(Debug, Clone, Serialize)]
pub struct SceneEntityDeletion {
    pub timestamp: Time,
    /// 0 matching id, 1 all
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct SceneUpdate {
    pub deletions: Vec<SceneEntityDeletion>,
    pub entities: Vec<SceneEntity>,
}

/// Foxglove log levels.
pub mod level {
    pub const INFO: u8 = 2;
    pub const WARNING: u8 = 3;
    pub const ERROR: u8 = 4;
}

#[derive(Debug, Clone, Serialize)]
pub struct Log {
    pub timestamp: Time,
    pub level: u8,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

impl Log {
    /// A trilimb log line (no source file or line).
    pub fn new(timestamp: Time, level: u8, message: String) -> Log {
        Log {
            timestamp,
            level,
            message,
            name: "trilimb".into(),
            file: String::new(),
            line: 0,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct PosesInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub poses: Vec<Pose>,
}
