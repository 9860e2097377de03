//! The robot model: kinematic tree, masses, shapes, worm actuators, ankles, cups and
//! contact spheres, loaded from the URDF and its sidecar, validated, then immutable.
//!
//! Frames follow REP-103 (x forward, y left, z up); units are SI (m, kg, rad).

mod sidecar;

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

fn finite_pos(file: &Path, key: &str, v: f64) -> Result<()> {
    if !v.is_finite() || v <= 0.0 {
        return Err(
            BadInput::new(file, key, format!("must be a finite number > 0, got {v}")).into(),
        );
    }
    Ok(())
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
    // Sidecar numbers.
    let w = side.worm;
    for (k, v) in [
        ("worm.speed_limit", w.speed_limit),
        ("worm.drive_torque", w.drive_torque),
        ("worm.hold_torque", w.hold_torque),
        ("worm.stiffness", w.stiffness),
        ("worm.damping", w.damping),
        ("worm.armature", w.armature),
        ("worm.stall_error_deg", w.stall_error_deg),
        ("ankle.stiffness", side.ankle.stiffness),
        ("ankle.damping", side.ankle.damping),
        ("ankle.brake_stiffness", side.ankle.brake_stiffness),
        ("ankle.brake_damping", side.ankle.brake_damping),
        ("ankle.brake_torque", side.ankle.brake_torque),
        ("cup.attach_distance", side.cup.attach_distance),
        ("cup.attach_max_tilt_deg", side.cup.attach_max_tilt_deg),
        ("cup.attach_max_speed", side.cup.attach_max_speed),
        ("cup.attach_max_spin", side.cup.attach_max_spin),
        ("cup.vacuum_delay", side.cup.vacuum_delay),
        ("cup.pull_off", side.cup.pull_off),
        ("cup.shear", side.cup.shear),
        ("cup.peel", side.cup.peel),
        ("cup.load_window", side.cup.load_window),
        ("cup.friction", side.cup.friction),
    ] {
        finite_pos(sp, k, v)?;
    }
    if w.hold_torque < w.drive_torque {
        return Err(BadInput::new(
            sp,
            "worm.hold_torque",
            "must be at least worm.drive_torque (a worm gear holds more than it drives)",
        )
        .into());
    }

    let robot = urdf_rs::read_from_string(&urdf_text)
        .map_err(|e| BadInput::new(up, "", format!("not a valid URDF: {e}")))?;
    if robot.links.is_empty() {
        return Err(BadInput::new(up, "<robot>", "has no <link>").into());
    }
    let mut index: HashMap<&str, LinkId> = HashMap::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for (i, l) in robot.links.iter().enumerate() {
        let loc = format!("link '{}'", l.name);
        if l.name.is_empty() {
            return Err(BadInput::new(up, format!("link #{i}"), "has no name").into());
        }
        if index.insert(l.name.as_str(), i).is_some() {
            return Err(BadInput::new(up, loc, "is defined twice").into());
        }
        let m = l.inertial.mass.value;
        if !m.is_finite() || m <= 0.0 {
            return Err(BadInput::new(
                up,
                format!("{loc} <inertial><mass>"),
                format!("must be finite and > 0, got {m}"),
            )
            .into());
        }
        let it = &l.inertial.inertia;
        let local = Matrix3::new(
            it.ixx, it.ixy, it.ixz, it.ixy, it.iyy, it.iyz, it.ixz, it.iyz, it.izz,
        );
        if local.iter().any(|v| !v.is_finite()) || it.ixx <= 0.0 || it.iyy <= 0.0 || it.izz <= 0.0 {
            return Err(BadInput::new(
                up,
                format!("{loc} <inertial><inertia>"),
                "diagonal must be finite and > 0",
            )
            .into());
        }
        let io = pose_of(&l.inertial.origin);
        if l.inertial
            .origin
            .xyz
            .0
            .iter()
            .chain(l.inertial.origin.rpy.0.iter())
            .any(|v| !v.is_finite())
        {
            return Err(BadInput::new(
                up,
                format!("{loc} <inertial><origin>"),
                "xyz and rpy must be finite",
            )
            .into());
        }
        let r = io.rotation.to_rotation_matrix();
        let inertia = r.matrix() * local * r.matrix().transpose();
        if inertia.symmetric_eigenvalues().iter().any(|&e| e <= 0.0) {
            return Err(BadInput::new(
                up,
                format!("{loc} <inertial><inertia>"),
                "is not positive definite",
            )
            .into());
        }
        let mut collision = Vec::new();
        for (ci, c) in l.collision.iter().enumerate() {
            let cloc = format!("{loc} <collision> #{ci}");
            let kind = match &c.geometry {
                urdf_rs::Geometry::Box { size } => {
                    let s = Vector3::from(size.0);
                    if s.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                        return Err(
                            BadInput::new(up, cloc, "box size must be finite and > 0").into()
                        );
                    }
                    ShapeKind::Box { half: s / 2.0 }
                }
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    finite_pos(up, &format!("{cloc} cylinder radius"), *radius)?;
                    finite_pos(up, &format!("{cloc} cylinder length"), *length)?;
                    ShapeKind::Cylinder {
                        radius: *radius,
                        length: *length,
                    }
                }
                urdf_rs::Geometry::Capsule { radius, length } => {
                    finite_pos(up, &format!("{cloc} capsule radius"), *radius)?;
                    finite_pos(up, &format!("{cloc} capsule length"), *length)?;
                    ShapeKind::Capsule {
                        radius: *radius,
                        length: *length,
                    }
                }
                urdf_rs::Geometry::Sphere { radius } => {
                    finite_pos(up, &format!("{cloc} sphere radius"), *radius)?;
                    ShapeKind::Sphere { radius: *radius }
                }
                urdf_rs::Geometry::Mesh { .. } => return Err(BadInput::new(
                    up,
                    cloc,
                    "mesh collision shapes are not supported; use box, cylinder, sphere or capsule",
                )
                .into()),
            };
            let origin = pose_of(&c.origin);
            if c.origin
                .xyz
                .0
                .iter()
                .chain(c.origin.rpy.0.iter())
                .any(|v| !v.is_finite())
                || origin
                    .translation
                    .vector
                    .iter()
                    .chain(origin.rotation.coords.iter())
                    .any(|v| !v.is_finite())
            {
                return Err(BadInput::new(up, cloc, "origin is not finite").into());
            }
            collision.push(Shape { kind, origin });
        }
        links.push(Link {
            name: l.name.clone(),
            mass: m,
            com: io.translation.vector,
            inertia,
            collision,
            parent_joint: None,
        });
    }

    // Joints: names, links, types, limits.
    struct RawJoint {
        name: String,
        parent: LinkId,
        child: LinkId,
        origin: Isometry3<f64>,
        axis: Unit<Vector3<f64>>,
        lower: f64,
        upper: f64,
        effort: f64,
        velocity: f64,
    }
    let mut raw = Vec::new();
    let mut jnames: HashMap<&str, ()> = HashMap::new();
    for j in &robot.joints {
        let loc = format!("joint '{}'", j.name);
        if jnames.insert(j.name.as_str(), ()).is_some() {
            return Err(BadInput::new(up, loc, "is defined twice").into());
        }
        if j.joint_type != urdf_rs::JointType::Revolute {
            return Err(BadInput::new(
                up,
                loc,
                format!(
                    "type {:?} is not supported: every joint of this robot is revolute",
                    j.joint_type
                ),
            )
            .into());
        }
        let parent = *index.get(j.parent.link.as_str()).ok_or_else(|| {
            BadInput::new(
                up,
                format!("{loc} <parent>"),
                format!("link '{}' does not exist", j.parent.link),
            )
        })?;
        let child = *index.get(j.child.link.as_str()).ok_or_else(|| {
            BadInput::new(
                up,
                format!("{loc} <child>"),
                format!("link '{}' does not exist", j.child.link),
            )
        })?;
        if parent == child {
            return Err(BadInput::new(up, loc, "parent and child are the same link").into());
        }
        let lim = &j.limit;
        if !lim.lower.is_finite() || !lim.upper.is_finite() {
            return Err(BadInput::new(
                up,
                format!("{loc} <limit>"),
                "lower and upper must be finite",
            )
            .into());
        }
        if lim.lower >= lim.upper {
            return Err(BadInput::new(
                up,
                format!("{loc} <limit>"),
                format!("lower {} must be below upper {}", lim.lower, lim.upper),
            )
            .into());
        }
        finite_pos(up, &format!("{loc} <limit effort>"), lim.effort)?;
        finite_pos(up, &format!("{loc} <limit velocity>"), lim.velocity)?;
        let a = Vector3::from(j.axis.xyz.0);
        if a.iter().any(|v| !v.is_finite()) || a.norm() < 1e-9 {
            return Err(BadInput::new(
                up,
                format!("{loc} <axis>"),
                "must be a finite non-zero vector",
            )
            .into());
        }
        let origin = pose_of(&j.origin);
        if j.origin
            .xyz
            .0
            .iter()
            .chain(j.origin.rpy.0.iter())
            .any(|v| !v.is_finite())
            || origin
                .translation
                .vector
                .iter()
                .chain(origin.rotation.coords.iter())
                .any(|v| !v.is_finite())
        {
            return Err(BadInput::new(up, format!("{loc} <origin>"), "is not finite").into());
        }
        if links[child].parent_joint.is_some() {
            return Err(BadInput::new(
                up,
                format!("{loc} <child>"),
                format!(
                    "link '{}' already has a parent joint (a kinematic loop)",
                    j.child.link
                ),
            )
            .into());
        }
        links[child].parent_joint = Some(raw.len());
        raw.push(RawJoint {
            name: j.name.clone(),
            parent,
            child,
            origin,
            axis: Unit::new_normalize(a),
            lower: lim.lower,
            upper: lim.upper,
            effort: lim.effort,
            velocity: lim.velocity,
        });
    }
    let root = index.get(side.base_link.as_str()).copied().ok_or_else(|| {
        BadInput::new(
            sp,
            "base_link",
            format!("link '{}' is not in the URDF", side.base_link),
        )
    })?;
    if links[root].parent_joint.is_some() {
        return Err(BadInput::new(
            up,
            format!("link '{}'", side.base_link),
            "is the base link but has a parent joint",
        )
        .into());
    }
    for l in &links {
        if l.parent_joint.is_none() && l.name != side.base_link {
            return Err(BadInput::new(
                up,
                format!("link '{}'", l.name),
                "has no parent joint and is not the base link (the tree is not connected)",
            )
            .into());
        }
    }
    // Tree order from the root, keeping the URDF's own order where it already has every
    // parent before its children. That order is what repeated passes over the joints in
    // file order give (each pass takes every joint whose parent link is reached by then);
    // it is computed here in one walk of the tree: a joint's pass is its parent joint's,
    // or one more when the parent joint comes later in the file; joints sort by (pass,
    // file position). Linear in the joints but for the sort; anything never reached sits
    // on a loop.
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    for (ji, j) in raw.iter().enumerate() {
        children[j.parent].push(ji);
    }
    let mut pass: Vec<Option<usize>> = vec![None; raw.len()];
    let mut stack: Vec<(usize, Option<usize>)> =
        children[root].iter().map(|&j| (j, None)).collect();
    while let Some((ji, parent_joint)) = stack.pop() {
        if pass[ji].is_some() {
            continue;
        }
        let p = match parent_joint {
            None => 0,
            Some(pj) => pass[pj].unwrap_or(0) + usize::from(pj > ji),
        };
        pass[ji] = Some(p);
        stack.extend(children[raw[ji].child].iter().map(|&c| (c, Some(ji))));
    }
    let mut order: Vec<usize> = (0..raw.len()).filter(|&j| pass[j].is_some()).collect();
    order.sort_by_key(|&j| (pass[j], j));
    if order.len() != raw.len() {
        let lost = raw
            .iter()
            .zip(&pass)
            .find(|(_, p)| p.is_none())
            .map(|(j, _)| j.name.clone())
            .unwrap_or_default();
        return Err(BadInput::new(
            up,
            format!("joint '{lost}'"),
            "is not reachable from the base link (a kinematic loop)",
        )
        .into());
    }
    let remap: HashMap<usize, usize> = order
        .iter()
        .enumerate()
        .map(|(new, &old)| (old, new))
        .collect();
    for l in links.iter_mut() {
        l.parent_joint = l.parent_joint.map(|j| remap[&j]);
    }

    // Limbs from the sidecar.
    let mut joints: Vec<Joint> = order
        .iter()
        .map(|&o| {
            let r = &raw[o];
            Joint {
                name: r.name.clone(),
                parent: r.parent,
                child: r.child,
                origin: r.origin,
                axis: r.axis,
                lower: r.lower,
                upper: r.upper,
                effort: r.effort,
                velocity: r.velocity,
                drive: JointDrive::Ankle,
                limb: usize::MAX,
            }
        })
        .collect();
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
        finite_pos(sp, &format!("{key}.radius"), b.radius)?;
        if !b.from.is_finite() || !b.to.is_finite() {
            return Err(BadInput::new(sp, format!("{key}.from"), "must be finite").into());
        }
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
            .ok_or_else(|| {
                BadInput::new(sp, format!("paper_joint_map.{k}"), "keys are theta<N>")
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
