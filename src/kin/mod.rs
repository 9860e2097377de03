//! Forward kinematics, closed-form leg inverse kinematics, stance IK and the centre
//! of mass, on the immutable [`RobotModel`]. Pure nalgebra, no physics.

pub mod check;
pub mod convert;
pub mod distance;
pub mod motion;
pub mod shape;
pub mod work;

use crate::model::{LinkId, RobotModel};
use crate::scenario::RobotSpec;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// World poses of every link for a base pose and a joint vector (`q[j]` for joint `j`, rad).
pub fn forward(model: &RobotModel, base: &Isometry3<f64>, q: &[f64]) -> Vec<Isometry3<f64>> {
    work::forward();
    let mut poses = vec![Isometry3::identity(); model.links.len()];
    poses[model.root] = *base;
    for (ji, j) in model.joints.iter().enumerate() {
        poses[j.child] = poses[j.parent] * j.transform(q[ji]);
    }
    poses
}

/// Centre of mass in the world (m).
pub fn center_of_mass(model: &RobotModel, poses: &[Isometry3<f64>]) -> Vector3<f64> {
    let mut acc = Vector3::zeros();
    for (l, p) in model.links.iter().zip(poses) {
        acc += l.mass * (p * Point3::from(l.com)).coords;
    }
    acc / model.total_mass()
}

/// World position of a cup's face centre and its outward axis (+x of the cup link).
pub fn cup_face(
    model: &RobotModel,
    poses: &[Isometry3<f64>],
    cup_link: LinkId,
) -> (Vector3<f64>, Vector3<f64>) {
    let p = poses[cup_link];
    let axis = p.rotation * Vector3::x();
    (
        (p * Point3::new(model.cup_geom.face_offset, 0.0, 0.0)).coords,
        axis,
    )
}

/// One solution of the leg IK: hip yaw, hip pitch, knee (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegSolution {
    pub q: [f64; 3],
    /// All three inside their joint limits.
    pub within_limits: bool,
}

/// Why a leg cannot reach a target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkFailure {
    /// The ankle target is farther than thigh + shank from the hip pitch axis, or closer
    /// than their difference (m is the planar distance).
    OutOfReach { distance: f64 },
    /// Solutions exist but every one violates a joint limit.
    JointLimits,
}

impl std::fmt::Display for IkFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IkFailure::OutOfReach { distance } => write!(
                f,
                "out of reach ({:.0} mm from the hip pitch axis in the leg plane)",
                distance * 1e3
            ),
            IkFailure::JointLimits => write!(f, "every solution breaks a joint limit"),
        }
    }
}

/// All closed-form solutions that put the ankle centre of limb `limb` at `target`
/// (in the base frame): two yaw branches times two knee branches.
pub fn leg_ik_all(
    model: &RobotModel,
    limb: usize,
    target: &Vector3<f64>,
) -> Result<Vec<LegSolution>, IkFailure> {
    work::ik();
    let g = model.limbs[limb].geom;
    let local = g
        .hip
        .inverse_transform_vector(&(target - g.hip.translation.vector));
    let yaw0 = local.y.atan2(local.x);
    let rh = (local.x * local.x + local.y * local.y).sqrt();
    let mut out = Vec::with_capacity(4);
    let mut nearest = f64::INFINITY;
    for (yaw, r) in [(yaw0, rh), (wrap(yaw0 + std::f64::consts::PI), -rh)] {
        let u = r - g.coxa;
        let w = local.z;
        let d2 = u * u + w * w;
        let cos_b = (d2 - g.thigh * g.thigh - g.shank * g.shank) / (2.0 * g.thigh * g.shank);
        if !(-1.0..=1.0).contains(&cos_b) {
            nearest = nearest.min(d2.sqrt());
            continue;
        }
        let b0 = cos_b.acos();
        for b in [-b0, b0] {
            let a = w.atan2(u) - (g.shank * b.sin()).atan2(g.thigh + g.shank * b.cos());
            let q = [yaw, a * g.pitch_sign, b * g.knee_sign];
            let within = model.limbs[limb].worm.iter().zip(q).all(|(&j, v)| {
                let jt = &model.joints[j];
                v >= jt.lower - 1e-12 && v <= jt.upper + 1e-12
            });
            out.push(LegSolution {
                q,
                within_limits: within,
            });
        }
    }
    if out.is_empty() {
        return Err(IkFailure::OutOfReach { distance: nearest });
    }
    Ok(out)
}

/// The solution inside the joint limits nearest to `reference` (rad).
pub fn leg_ik(
    model: &RobotModel,
    limb: usize,
    target: &Vector3<f64>,
    reference: &[f64; 3],
) -> Result<[f64; 3], IkFailure> {
    let sols = leg_ik_all(model, limb, target)?;
    sols.iter()
        .filter(|s| s.within_limits)
        .min_by(|a, b| dist3(&a.q, reference).total_cmp(&dist3(&b.q, reference)))
        .map(|s| s.q)
        .ok_or(IkFailure::JointLimits)
}

/// Ankle centre in the world for a cup held flush on a surface: the face point plus
/// the face offset along the surface normal.
pub fn ankle_over_face(
    model: &RobotModel,
    face: &Vector3<f64>,
    normal: &Vector3<f64>,
) -> Vector3<f64> {
    face + normal * model.cup_geom.face_offset
}

/// The ankle angles (roll about the shank, pitch, yaw; rad) that hold `limb`'s cup at the
/// world rotation `cup`, given link poses computed with that ankle at zero. The model's
/// ankle is roll (x), pitch (y), yaw (z) in series with coincident frames, so this is an
/// intrinsic x-y-z Euler decomposition of the cup's rotation relative to the shank end.
pub fn ankle_angles(
    model: &RobotModel,
    limb: usize,
    poses_zero_ankle: &[Isometry3<f64>],
    cup: &UnitQuaternion<f64>,
) -> [f64; 3] {
    let r0 = poses_zero_ankle[model.limbs[limb].cup_link].rotation;
    // R = Rx(r) Ry(p) Rz(y), so Rᵀ = Rz(−y) Ry(−p) Rx(−r), whose nalgebra Euler angles
    // (roll, pitch, yaw of Rz Ry Rx) are (−r, −p, −y).
    let (a, b, g) = (r0.inverse() * cup).inverse().euler_angles();
    [-a, -b, -g]
}

/// Stance IK: the worm joint angles of `limb` that keep its held cup's ankle centre at
/// `ankle` (world) while the body is at `base` (world). The cup itself is held by its
/// joint; the passive ankle takes up the orientation.
pub fn stance_ik(
    model: &RobotModel,
    limb: usize,
    base: &Isometry3<f64>,
    ankle: &Vector3<f64>,
    reference: &[f64; 3],
) -> Result<[f64; 3], IkFailure> {
    let target = base.inverse_transform_point(&Point3::from(*ankle)).coords;
    leg_ik(model, limb, &target, reference)
}

fn dist3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum()
}

fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut x = a % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x < -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// The start configuration of a scenario's robot: every leg at the stance angles, cups
/// flush on the floor. Returns the base pose and the joint vector.
pub fn start_pose(model: &RobotModel, robot: &RobotSpec) -> (Isometry3<f64>, Vec<f64>) {
    let mut q = vec![0.0; model.joints.len()];
    for (li, l) in model.limbs.iter().enumerate() {
        q[l.worm[0]] = robot.stance_hip_yaw_deg[li].to_radians();
        q[l.worm[1]] = robot.stance_hip_pitch_deg.to_radians();
        q[l.worm[2]] = robot.stance_knee_deg.to_radians();
    }
    let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, robot.base_yaw_deg.to_radians());
    let probe = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), rot);
    // Each cup flush on the floor: the ankle pitch that turns the cup axis straight
    // down (golden-section search over the ankle's range).
    for l in &model.limbs {
        let j = l.ankle[1];
        let misalign = |a: f64, q: &mut Vec<f64>| {
            q[j] = a;
            let poses = forward(model, &probe, q);
            1.0 - cup_face(model, &poses, l.cup_link).1.dot(&-Vector3::z())
        };
        let (mut lo, mut hi) = (model.joints[j].lower, model.joints[j].upper);
        let g = 0.618_033_988_749_895;
        for _ in 0..80 {
            let a = hi - g * (hi - lo);
            let b = lo + g * (hi - lo);
            if misalign(a, &mut q) < misalign(b, &mut q) {
                hi = b;
            } else {
                lo = a;
            }
        }
        q[j] = 0.5 * (lo + hi);
    }
    let poses = forward(model, &probe, &q);
    let lowest = model
        .limbs
        .iter()
        .map(|l| cup_face(model, &poses, l.cup_link).0.z)
        .fold(f64::INFINITY, f64::min);
    let base = Isometry3::from_parts(
        Translation3::new(robot.base_xy[0], robot.base_xy[1], -lowest),
        rot,
    );
    (base, q)
}
