//! The operator of a live view: a client publishes JSON on [`OPERATOR_TOPIC`] (or a
//! `geometry_msgs/PointStamped` on [`CLICKED_POINT_TOPIC`]) to drop an obstacle into the
//! running world, and every message gets an answer on [`STATUS_TOPIC`]: accepted, with the
//! simulated time the obstacle appeared, or refused, with the reason. Client input is
//! bounded as a scenario's is (positions within ±[`limits::DISTANCE`] m, sizes within
//! [[`limits::MIN_SIZE`], [`MAX_OPERATOR_SIZE`]] m); no message can stop the run.
//!
//! The drop's JSON: `{"shape": "sphere", "radius": 0.03, "xyz": [x, y, z]}`, also `"box"`
//! with `"size": [x, y, z]`, `"capsule"` or `"cylinder"` with `radius` and `length`;
//! optional `"name"`, `"rpy_deg"`, `"frame_id"` (a link of the robot, or `world`).

use super::messages::{OperatorObstacle, OperatorOutcome};
use crate::scenario::{limits, ObstacleShape, ObstacleSpec};
use nalgebra::{Isometry3, Point3, UnitQuaternion};

/// Where a client drops an obstacle (JSON; the server advertises the schema
/// `operatorobstacle.OperatorObstacle` on it and echoes every accepted drop).
pub const OPERATOR_TOPIC: &str = "/operator/obstacle";
/// A `geometry_msgs/PointStamped` as JSON: a ball of [`CLICKED_BALL_RADIUS`] is dropped
/// resting on the point (for clients that publish points; Lichtblick's 3D panel offers its
/// publish-point tool only on ROS data sources).
pub const CLICKED_POINT_TOPIC: &str = "/clicked_point";
/// The answers, one per operator message (`operatorreply.OperatorReply`).
pub const STATUS_TOPIC: &str = "/operator/status";
/// m
pub const CLICKED_BALL_RADIUS: f64 = 0.03;
/// Friction of a dropped obstacle (the scenario files' default).
pub const OPERATOR_FRICTION: f64 = 0.8;
/// m: the largest obstacle an operator may drop (any dimension).
pub const MAX_OPERATOR_SIZE: f64 = 1.0;
/// deg: the largest roll, pitch or yaw of a drop (one turn).
pub const MAX_OPERATOR_ANGLE: f64 = 360.0;
/// Bytes of one operator message (a drop is a few hundred).
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

/// Why an operator message was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub outcome: OperatorOutcome,
    /// For people.
    pub reason: String,
}

fn refuse(outcome: OperatorOutcome, reason: impl Into<String>) -> Refusal {
    Refusal {
        outcome,
        reason: reason.into(),
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Drop {
    #[serde(default)]
    name: Option<String>,
    shape: ObstacleShape,
    #[serde(default)]
    radius: Option<f64>,
    #[serde(default)]
    size: Option<[f64; 3]>,
    #[serde(default)]
    length: Option<f64>,
    xyz: [f64; 3],
    #[serde(default)]
    rpy_deg: [f64; 3],
    #[serde(default)]
    frame_id: Option<String>,
}

#[derive(serde::Deserialize)]
struct PointStamped {
    #[serde(default)]
    header: Option<Header>,
    point: Xyz,
}

#[derive(serde::Deserialize)]
struct Header {
    #[serde(default)]
    frame_id: String,
}

#[derive(serde::Deserialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

/// World poses of the run's named frames (`world` and every link) at the last tick.
pub type Frames = [(String, Isometry3<f64>)];

fn frame<'a>(frames: &'a Frames, name: &str) -> Result<Option<&'a Isometry3<f64>>, Refusal> {
    if name.is_empty() || name == "world" {
        return Ok(None);
    }
    frames
        .iter()
        .find(|(n, _)| n == name)
        .map(|f| Some(&f.1))
        .ok_or_else(|| {
            refuse(
                OperatorOutcome::UnknownFrame,
                format!("frame_id '{name}': the run has no such frame (world or a link)"),
            )
        })
}

fn malformed(e: serde_json::Error) -> Refusal {
    refuse(OperatorOutcome::Malformed, format!("not a drop: {e}"))
}

fn spec(name: String, shape: ObstacleShape, xyz: [f64; 3], rpy_deg: [f64; 3]) -> ObstacleSpec {
    ObstacleSpec {
        name,
        shape,
        radius: None,
        size: None,
        length: None,
        spawn: 0.0,
        spawn_jitter: 0.0,
        despawn: None,
        xyz,
        rpy_deg,
        path: Vec::new(),
        friction: OPERATOR_FRICTION,
        mass: None,
        velocity: None,
    }
}

/// The obstacle a client message asks for, placed in the world (`n`: its number among the
/// operator's drops, for its default name `operator_<n>`). Ok(None): a topic that drops
/// nothing. The name is not checked here (see [`Names`]).
pub fn parse_drop(
    topic: &str,
    payload: &[u8],
    frames: &Frames,
    n: usize,
) -> Result<Option<ObstacleSpec>, Refusal> {
    if payload.len() > MAX_MESSAGE_BYTES {
        return Err(refuse(
            OperatorOutcome::Malformed,
            format!(
                "{} bytes: more than {MAX_MESSAGE_BYTES} for one drop",
                payload.len()
            ),
        ));
    }
    let default_name = || format!("operator_{n}");
    let s = match topic {
        OPERATOR_TOPIC => {
            let d: Drop = serde_json::from_slice(payload).map_err(malformed)?;
            finite(&d.xyz, "xyz")?;
            finite(&d.rpy_deg, "rpy_deg")?;
            let f = frame(frames, d.frame_id.as_deref().unwrap_or(""))?;
            let (xyz, rpy) = match f {
                None => (d.xyz, d.rpy_deg),
                Some(f) => {
                    let w = f * Point3::from(d.xyz);
                    // An orientation given in a link frame, turned into the world's.
                    let [r, p, y] = d.rpy_deg.map(f64::to_radians);
                    let (a, b, c) =
                        (f.rotation * UnitQuaternion::from_euler_angles(r, p, y)).euler_angles();
                    ([w.x, w.y, w.z], [a, b, c].map(f64::to_degrees))
                }
            };
            let name = d
                .name
                .filter(|n| !n.is_empty())
                .unwrap_or_else(default_name);
            let mut s = spec(name, d.shape, xyz, rpy);
            s.radius = d.radius;
            s.size = d.size;
            s.length = d.length;
            s
        }
        CLICKED_POINT_TOPIC => {
            let p: PointStamped = serde_json::from_slice(payload).map_err(malformed)?;
            let at = [p.point.x, p.point.y, p.point.z];
            finite(&at, "point")?;
            let fid = p.header.map(|h| h.frame_id).unwrap_or_default();
            let w = match frame(frames, &fid)? {
                None => at,
                Some(f) => {
                    let w = f * Point3::from(at);
                    [w.x, w.y, w.z]
                }
            };
            let mut s = spec(
                default_name(),
                ObstacleShape::Sphere,
                [w[0], w[1], w[2] + CLICKED_BALL_RADIUS],
                [0.0; 3],
            );
            s.radius = Some(CLICKED_BALL_RADIUS);
            s
        }
        _ => return Ok(None),
    };
    check(&s)?;
    Ok(Some(s))
}

fn finite(v: &[f64], what: &str) -> Result<(), Refusal> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(refuse(
            OperatorOutcome::OutOfBounds,
            format!("{what}: every number must be finite"),
        ))
    }
}

/// The operator's bounds: sizes the shape needs and only those, positions and angles.
fn check(s: &ObstacleSpec) -> Result<(), Refusal> {
    let what = format!("{:?}", s.shape).to_lowercase();
    let dim = |key: &str, v: Option<f64>| match v {
        Some(x) if (limits::MIN_SIZE..=MAX_OPERATOR_SIZE).contains(&x) => Ok(()),
        Some(x) => Err(refuse(
            OperatorOutcome::OutOfBounds,
            format!(
                "{key} {x}: expected a size in [{}, {MAX_OPERATOR_SIZE}] m",
                limits::MIN_SIZE
            ),
        )),
        None => Err(refuse(
            OperatorOutcome::Missing,
            format!("a {what} needs {key}"),
        )),
    };
    let unused = |key: &str, set: bool| {
        if set {
            Err(refuse(
                OperatorOutcome::Malformed,
                format!("a {what} has no {key}"),
            ))
        } else {
            Ok(())
        }
    };
    match s.shape {
        ObstacleShape::Sphere => {
            dim("radius", s.radius)?;
            unused("size", s.size.is_some())?;
            unused("length", s.length.is_some())?;
        }
        ObstacleShape::Capsule | ObstacleShape::Cylinder => {
            dim("radius", s.radius)?;
            dim("length", s.length)?;
            unused("size", s.size.is_some())?;
        }
        ObstacleShape::Box => {
            let z = s
                .size
                .ok_or_else(|| refuse(OperatorOutcome::Missing, "a box needs size"))?;
            for v in z {
                dim("size", Some(v))?;
            }
            unused("radius", s.radius.is_some())?;
            unused("length", s.length.is_some())?;
        }
    }
    if let Some(x) = s.xyz.iter().find(|x| x.abs() > limits::DISTANCE) {
        return Err(refuse(
            OperatorOutcome::OutOfBounds,
            format!(
                "xyz {x} m: positions must lie within ±{} m",
                limits::DISTANCE
            ),
        ));
    }
    if let Some(a) = s.rpy_deg.iter().find(|a| a.abs() > MAX_OPERATOR_ANGLE) {
        return Err(refuse(
            OperatorOutcome::OutOfBounds,
            format!("rpy_deg {a}: angles must lie within ±{MAX_OPERATOR_ANGLE} deg"),
        ));
    }
    Ok(())
}

/// The names in the world and already dropped: a drop may not reuse one.
#[derive(Debug, Default)]
pub struct Names(std::collections::BTreeSet<String>);

impl Names {
    /// Takes `name`, or refuses it if it is taken.
    pub fn take(&mut self, name: &str) -> Result<(), Refusal> {
        if self.0.insert(name.to_string()) {
            Ok(())
        } else {
            Err(refuse(
                OperatorOutcome::DuplicateName,
                format!("name '{name}' is already used by an obstacle of this run"),
            ))
        }
    }

    /// Marks the scenario's own obstacles as taken.
    pub fn reserve<'a>(&mut self, names: impl IntoIterator<Item = &'a str>) {
        self.0.extend(names.into_iter().map(str::to_string));
    }
}

/// The echo of an accepted drop on [`OPERATOR_TOPIC`] (as the run placed it).
pub fn echo(s: &ObstacleSpec) -> OperatorObstacle {
    OperatorObstacle {
        name: s.name.clone(),
        shape: format!("{:?}", s.shape).to_lowercase(),
        radius: s.radius,
        size: s.size.map(|z| z.to_vec()).unwrap_or_default(),
        length: s.length,
        xyz: s.xyz,
        rpy_deg: s.rpy_deg,
        frame_id: "world".into(),
    }
}
