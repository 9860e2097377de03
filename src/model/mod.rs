//! The robot model: kinematic tree, masses, shapes, worm actuators, ankles, cups and
//! contact spheres, loaded from the URDF and its sidecar, validated, then immutable.
//!
//! Frames follow REP-103 (x forward, y left, z up); units are SI (m, kg, rad).

pub mod limits;
mod sidecar;
mod urdf;
mod xml;

pub use sidecar::{AnkleParams, BarSpec, CupParams, WormParams};

use crate::error::{read_text, BadInput, Result};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Index of a link in [`RobotModel::links`].
pub type LinkId = usize;
/// Index of a joint in [`RobotModel::joints`].
pub type JointId = usize;

/// Largest model file accepted (bytes).
pub const MAX_MODEL_FILE_BYTES: u64 = 4 << 20;

/// Most `[[bar]]` entries of a sidecar.
pub const MAX_BARS: usize = 64;

/// Most contact spheres on one bar (`bar.count`; the paper uses 6).
pub const MAX_SPHERES_PER_BAR: usize = 1000;

/// Most links of a URDF (this robot has 22), and so most joints: loading is linear in
/// them (a 10,000-link chain loads in a second), what costs per tick is bounded by the
/// collision shapes below.
pub const MAX_LINKS: usize = 100_000;

/// Most collision shapes of one link, and of the whole URDF: each is checked against every
/// obstacle at every control tick.
pub const MAX_SHAPES_PER_LINK: usize = 100;
pub const MAX_SHAPES: usize = 1000;

/// The limbs' names, each given once (scenarios, rule files and logs use them).
pub const LIMB_NAMES: [&str; 3] = ["a", "b", "c"];

/// The paper's joint numbers on the moving limb (`paper_joint_map` keys theta3..theta7).
pub const PAPER_JOINTS: std::ops::RangeInclusive<u8> = 3..=7;

/// A simple collision or visual primitive in its link's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeKind {
    /// Half extents (m).
    Box {
        half: Vector3<f64>,
    },
    /// Cylinder along the shape frame's z axis, as in URDF.
    Cylinder {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// Capsule along the shape frame's z axis; `length` is the cylinder part.
    Capsule {
        radius: f64,
        length: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    pub kind: ShapeKind,
    /// Shape frame in the link frame.
    pub origin: Isometry3<f64>,
}

#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    /// kg
    pub mass: f64,
    /// Centre of mass in the link frame (m).
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in the link frame (kg·m²).
    pub inertia: Matrix3<f64>,
    pub collision: Vec<Shape>,
    /// The joint whose child this link is (None for the root).
    pub parent_joint: Option<JointId>,
}

/// What drives a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointDrive {
    /// A self-locking worm-gear servo.
    Worm,
    /// A passive spring-centred ankle axis with a brake.
    Ankle,
}

#[derive(Debug, Clone)]
pub struct Joint {
    pub name: String,
    pub parent: LinkId,
    pub child: LinkId,
    /// Joint frame in the parent link frame (the URDF origin).
    pub origin: Isometry3<f64>,
    /// Rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// rad
    pub lower: f64,
    /// rad
    pub upper: f64,
    /// N·m
    pub effort: f64,
    /// rad/s
    pub velocity: f64,
    pub drive: JointDrive,
    /// Index of the limb the joint belongs to.
    pub limb: usize,
}

impl Joint {
    /// The transform from the parent link frame to the child link frame at angle `q`.
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        self.origin * UnitQuaternion::from_axis_angle(&self.axis, q)
    }
}

/// One leg: three worm joints, a three-axis passive ankle and a cup.
#[derive(Debug, Clone)]
pub struct Limb {
    pub name: String,
    /// hip yaw, hip pitch, knee
    pub worm: [JointId; 3],
    /// roll, pitch, yaw from the shank out
    pub ankle: [JointId; 3],
    pub cup_link: LinkId,
    /// Leg geometry used by the closed-form inverse kinematics.
    pub geom: LegGeometry,
}

/// The numbers the closed-form leg IK needs, read off the URDF and checked.
#[derive(Debug, Clone, Copy)]
pub struct LegGeometry {
    /// Hip yaw joint frame in the base frame.
    pub hip: Isometry3<f64>,
    /// Coxa length: hip yaw axis to hip pitch axis (m).
    pub coxa: f64,
    /// Thigh length: hip pitch to knee (m).
    pub thigh: f64,
    /// Shank length: knee to the ankle centre (m).
    pub shank: f64,
    /// +1 when a positive hip pitch lifts the thigh, −1 otherwise.
    pub pitch_sign: f64,
    /// +1 when a positive knee angle lifts the shank, −1 otherwise.
    pub knee_sign: f64,
}

/// Suction cup geometry, read off the cup link's collision cylinder.
#[derive(Debug, Clone, Copy)]
pub struct CupGeometry {
    /// m
    pub radius: f64,
    /// Ankle centre to the cup face along the cup axis (+x of the cup link) (m).
    pub face_offset: f64,
}

/// A contact sphere on a bar (SPEC section 5.4).
#[derive(Debug, Clone, Copy)]
pub struct ContactSphere {
    pub link: LinkId,
    /// Centre in the link frame (m).
    pub center: Vector3<f64>,
    /// m
    pub radius: f64,
}

/// The loaded, validated robot. Immutable during a run.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub name: String,
    pub links: Vec<Link>,
    /// Joints in tree order: every joint's parent link is reached before it.
    pub joints: Vec<Joint>,
    pub root: LinkId,
    pub limbs: Vec<Limb>,
    pub worm: WormParams,
    pub ankle: AnkleParams,
    pub cup: CupParams,
    pub cup_geom: CupGeometry,
    pub contact_spheres: Vec<ContactSphere>,
    /// The paper's joint number (3..7) to the role on the moving limb (0 yaw, 1 pitch, 2 knee).
    pub paper_joint_map: Vec<(u8, usize)>,
    pub urdf_path: PathBuf,
    pub sidecar_path: PathBuf,
    pub urdf_text: String,
    pub sidecar_text: String,
}

impl RobotModel {
    /// Loads the sidecar at `sidecar_path` and the URDF it names.
    pub fn load(sidecar_path: &Path) -> Result<RobotModel> {
        let sidecar_text = read_text(sidecar_path, MAX_MODEL_FILE_BYTES)?;
        let side: sidecar::SidecarFile = toml::from_str(&sidecar_text)
            .map_err(|e| crate::error::toml_error(sidecar_path, &sidecar_text, &e))?;
        let urdf_path = sidecar_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&side.urdf);
        let urdf_text = read_text(&urdf_path, MAX_MODEL_FILE_BYTES)?;
        build(sidecar_path, &sidecar_text, side, &urdf_path, urdf_text)
    }

    /// Builds a model from the sidecar and URDF texts as if read from those paths (the
    /// sidecar's `urdf` key is not followed). For tools and fuzzing.
    pub fn from_texts(
        sidecar_path: &Path,
        sidecar_text: &str,
        urdf_path: &Path,
        urdf_text: String,
    ) -> Result<RobotModel> {
        let side: sidecar::SidecarFile = toml::from_str(sidecar_text)
            .map_err(|e| crate::error::toml_error(sidecar_path, sidecar_text, &e))?;
        build(sidecar_path, sidecar_text, side, urdf_path, urdf_text)
    }

    pub fn link_id(&self, name: &str) -> Option<LinkId> {
        self.links.iter().position(|l| l.name == name)
    }

    pub fn joint_id(&self, name: &str) -> Option<JointId> {
        self.joints.iter().position(|j| j.name == name)
    }

    pub fn limb_id(&self, name: &str) -> Option<usize> {
        self.limbs.iter().position(|l| l.name == name)
    }

    /// kg
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }
}

fn pose_of(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

fn build(
    sidecar_path: &Path,
    sidecar_text: &str,
    side: sidecar::SidecarFile,
    urdf_path: &Path,
    urdf_text: String,
) -> Result<RobotModel> {
    let sp = sidecar_path;
    let up = urdf_path;
    // Sidecar numbers, each within its physical bound.
    side.check(sp)?;
    let w = side.worm;
    if w.hold_torque < w.drive_torque {
        return Err(BadInput::new(
            sp,
            "worm.hold_torque",
            "must be at least worm.drive_torque (a worm gear holds more than it drives)",
        )
        .into());
    }

    xml::check_structure(up, &urdf_text)?;
    let robot = urdf_rs::read_from_string(&urdf_text)
        .map_err(|e| BadInput::new(up, "", format!("not a valid URDF: {e}")))?;
    if robot.links.is_empty() {
        return Err(BadInput::new(up, "<robot>", "has no <link>").into());
    }
    let (mut links, index) = urdf::links(up, &robot)?;
    let (mut joints, root) = urdf::joints(up, sp, &side.base_link, &robot, &index, &mut links)?;
    // Limbs from the sidecar.
    let joint_index: HashMap<&str, JointId> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    let jid = |name: &str, key: &str| -> Result<JointId> {
        joint_index.get(name).copied().ok_or_else(|| {
            BadInput::new(sp, key, format!("joint '{name}' is not in the URDF")).into()
        })
    };
    if side.limb.len() != 3 {
        return Err(BadInput::new(
            sp,
            "limb",
            format!(
                "the robot has three limbs, the file lists {}",
                side.limb.len()
            ),
        )
        .into());
    }
    let mut limbs = Vec::new();
    let mut assigned: Vec<(JointId, JointDrive, usize)> = Vec::new();
    for (li, l) in side.limb.iter().enumerate() {
        let key = format!("limb[{li}]");
        // Scenarios, rule files and logs name the limbs a, b and c: each once.
        if !LIMB_NAMES.contains(&l.name.as_str()) {
            return Err(BadInput::new(
                sp,
                format!("{key}.name"),
                format!("'{}' is not a limb name (a, b or c)", l.name),
            )
            .into());
        }
        if side.limb[..li].iter().any(|o| o.name == l.name) {
            return Err(BadInput::new(
                sp,
                format!("{key}.name"),
                format!("limb '{}' is listed twice", l.name),
            )
            .into());
        }
        if l.worm.len() != 3 {
            return Err(BadInput::new(
                sp,
                format!("{key}.worm"),
                "must list hip yaw, hip pitch and knee",
            )
            .into());
        }
        if l.ankle.len() != 3 {
            return Err(BadInput::new(
                sp,
                format!("{key}.ankle"),
                "must list the three ankle joints",
            )
            .into());
        }
        let worm = [
            jid(&l.worm[0], &format!("{key}.worm"))?,
            jid(&l.worm[1], &format!("{key}.worm"))?,
            jid(&l.worm[2], &format!("{key}.worm"))?,
        ];
        let ankle = [
            jid(&l.ankle[0], &format!("{key}.ankle"))?,
            jid(&l.ankle[1], &format!("{key}.ankle"))?,
            jid(&l.ankle[2], &format!("{key}.ankle"))?,
        ];
        let cup_link = *index.get(l.cup.as_str()).ok_or_else(|| {
            BadInput::new(
                sp,
                format!("{key}.cup"),
                format!("link '{}' is not in the URDF", l.cup),
            )
        })?;
        // Chain check: base -> yaw -> pitch -> knee -> roll -> pitch -> yaw -> cup.
        let chain: Vec<JointId> = worm.iter().chain(ankle.iter()).copied().collect();
        let mut parent = root;
        for &j in &chain {
            if joints[j].parent != parent {
                return Err(BadInput::new(sp, key.clone(), format!("joint '{}' does not follow the previous joint of the limb in the URDF tree", joints[j].name)).into());
            }
            parent = joints[j].child;
        }
        if parent != cup_link {
            return Err(BadInput::new(
                sp,
                format!("{key}.cup"),
                format!("link '{}' is not the child of the last ankle joint", l.cup),
            )
            .into());
        }
        for &j in &worm {
            assigned.push((j, JointDrive::Worm, li));
        }
        for &j in &ankle {
            assigned.push((j, JointDrive::Ankle, li));
        }
        let geom = leg_geometry(up, &joints, worm, ankle)?;
        limbs.push(Limb {
            name: l.name.clone(),
            worm,
            ankle,
            cup_link,
            geom,
        });
    }
    for (j, d, li) in assigned {
        if joints[j].limb != usize::MAX {
            return Err(BadInput::new(
                sp,
                "limb",
                format!("joint '{}' is listed twice", joints[j].name),
            )
            .into());
        }
        joints[j].drive = d;
        joints[j].limb = li;
    }
    if let Some(j) = joints.iter().find(|j| j.limb == usize::MAX) {
        return Err(
            BadInput::new(sp, "limb", format!("joint '{}' belongs to no limb", j.name)).into(),
        );
    }
    // Cup geometry from the first cup's collision cylinder.
    let cup_shape = links[limbs[0].cup_link].collision.first().ok_or_else(|| {
        BadInput::new(
            up,
            format!("link '{}'", links[limbs[0].cup_link].name),
            "a cup link needs a collision cylinder",
        )
    })?;
    let cup_geom = match cup_shape.kind {
        ShapeKind::Cylinder { radius, length } => CupGeometry {
            radius,
            face_offset: cup_shape.origin.translation.vector.x + length / 2.0,
        },
        _ => {
            return Err(BadInput::new(
                up,
                format!("link '{}'", links[limbs[0].cup_link].name),
                "a cup's collision shape must be a cylinder",
            )
            .into())
        }
    };
    // Contact spheres.
    let mut contact_spheres = Vec::new();
    if side.bar.len() > MAX_BARS {
        return Err(BadInput::new(
            sp,
            "bar",
            format!("lists {} bars, at most {MAX_BARS} allowed", side.bar.len()),
        )
        .into());
    }
    for (bi, b) in side.bar.iter().enumerate() {
        let key = format!("bar[{bi}]");
        if b.count == 0 || b.count > MAX_SPHERES_PER_BAR {
            return Err(BadInput::new(
                sp,
                format!("{key}.count"),
                format!("must be in 1..={MAX_SPHERES_PER_BAR}, got {}", b.count),
            )
            .into());
        }
        limits::check(sp, &format!("{key}.radius"), b.radius, limits::SHAPE_SIZE)?;
        limits::check(sp, &format!("{key}.from"), b.from, limits::OFFSET)?;
        limits::check(sp, &format!("{key}.to"), b.to, limits::OFFSET)?;
        for l in &limbs {
            let name = format!("{}_{}", l.name, b.link_suffix);
            let link = *index.get(name.as_str()).ok_or_else(|| {
                BadInput::new(
                    sp,
                    format!("{key}.link_suffix"),
                    format!("link '{name}' is not in the URDF"),
                )
            })?;
            for k in 0..b.count {
                let t = if b.count == 1 {
                    0.5
                } else {
                    k as f64 / (b.count - 1) as f64
                };
                contact_spheres.push(ContactSphere {
                    link,
                    center: Vector3::new(b.from + t * (b.to - b.from), 0.0, 0.0),
                    radius: b.radius,
                });
            }
        }
    }
    let mut paper_joint_map = Vec::new();
    for (k, v) in &side.paper_joint_map {
        let n: u8 = k
            .strip_prefix("theta")
            .and_then(|s| s.parse().ok())
            .filter(|n| PAPER_JOINTS.contains(n))
            .ok_or_else(|| {
                BadInput::new(
                    sp,
                    format!("paper_joint_map.{k}"),
                    format!(
                        "is not one of the paper's joints on the moving limb (theta{} to theta{})",
                        PAPER_JOINTS.start(),
                        PAPER_JOINTS.end()
                    ),
                )
            })?;
        let role = match v.as_str() {
            "hip_yaw" => 0,
            "hip_pitch" => 1,
            "knee" => 2,
            _ => {
                return Err(BadInput::new(
                    sp,
                    format!("paper_joint_map.{k}"),
                    format!("'{v}' is not hip_yaw, hip_pitch or knee"),
                )
                .into())
            }
        };
        paper_joint_map.push((n, role));
    }
    let _ = sidecar_text;
    Ok(RobotModel {
        name: robot.name.clone(),
        links,
        joints,
        root,
        limbs,
        worm: side.worm,
        ankle: side.ankle,
        cup: side.cup,
        cup_geom,
        contact_spheres,
        paper_joint_map,
        urdf_path: urdf_path.to_path_buf(),
        sidecar_path: sidecar_path.to_path_buf(),
        urdf_text,
        sidecar_text: sidecar_text.to_string(),
    })
}

/// Reads the closed-form IK geometry of one leg and checks the structure it assumes:
/// hip yaw about the joint frame's z, pitch and knee axes parallel to ±y and offset along
/// x, three intersecting ankle axes at the end of the shank.
fn leg_geometry(
    up: &Path,
    joints: &[Joint],
    worm: [JointId; 3],
    ankle: [JointId; 3],
) -> Result<LegGeometry> {
    let tol = 1e-9;
    let yaw = &joints[worm[0]];
    let pitch = &joints[worm[1]];
    let knee = &joints[worm[2]];
    let bad = |j: &Joint, what: &str| -> crate::error::Error {
        BadInput::new(
            up,
            format!("joint '{}'", j.name),
            format!("leg IK needs {what}"),
        )
        .into()
    };
    if (yaw.axis.into_inner() - Vector3::z()).norm() > tol {
        return Err(bad(yaw, "the hip yaw axis along z (0 0 1)"));
    }
    for j in [pitch, knee] {
        if j.axis.x.abs() > tol || j.axis.z.abs() > tol {
            return Err(bad(j, "the axis along ±y"));
        }
        if j.origin.rotation.angle() > tol {
            return Err(bad(j, "an origin without rotation"));
        }
        let t = j.origin.translation.vector;
        if t.y.abs() > tol || t.z.abs() > tol || t.x <= 0.0 {
            return Err(bad(j, "an origin offset along +x only"));
        }
    }
    let roll = &joints[ankle[0]];
    let t = roll.origin.translation.vector;
    if t.y.abs() > tol || t.z.abs() > tol || t.x <= 0.0 || roll.origin.rotation.angle() > tol {
        return Err(bad(roll, "the ankle at +x of the shank, unrotated"));
    }
    for &a in &ankle[1..] {
        let j = &joints[a];
        if j.origin.translation.vector.norm() > tol || j.origin.rotation.angle() > tol {
            return Err(bad(j, "the ankle axes to intersect (zero origin)"));
        }
    }
    Ok(LegGeometry {
        hip: yaw.origin,
        coxa: pitch.origin.translation.vector.x,
        thigh: knee.origin.translation.vector.x,
        shank: t.x,
        pitch_sign: -pitch.axis.y.signum(),
        knee_sign: -knee.axis.y.signum(),
    })
}
