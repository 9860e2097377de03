//! The sidecar file beside the URDF: actuators, cups, contact spheres and the paper's
//! joint map (what URDF cannot say).

use super::limits::{self, Bound};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SidecarFile {
    /// URDF path, relative to the sidecar file.
    pub urdf: String,
    pub base_link: String,
    pub worm: WormParams,
    pub ankle: AnkleParams,
    pub cup: CupParams,
    pub limb: Vec<LimbSpec>,
    #[serde(default)]
    pub bar: Vec<BarSpec>,
    pub paper_joint_map: BTreeMap<String, String>,
}

/// Worm-gear joint actuator (SPEC section 2): a position servo that never back-drives.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WormParams {
    /// rad/s
    pub speed_limit: f64,
    /// N·m the motor can drive against.
    pub drive_torque: f64,
    /// N·m the self-locking gear holds while the servo is not commanded to move.
    pub hold_torque: f64,
    /// N·m/rad
    pub stiffness: f64,
    /// N·m·s/rad
    pub damping: f64,
    /// kg·m²
    pub armature: f64,
    /// deg
    pub stall_error_deg: f64,
}

/// Passive spring-centred ankle and its brake (SPEC section 2).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnkleParams {
    /// N·m/rad while free.
    pub stiffness: f64,
    /// N·m·s/rad while free.
    pub damping: f64,
    /// N·m/rad while braked.
    pub brake_stiffness: f64,
    /// N·m·s/rad while braked.
    pub brake_damping: f64,
    /// N·m the brake holds.
    pub brake_torque: f64,
}

/// Suction cup attach conditions and holding limits (SPEC section 3).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CupParams {
    /// m, face centre to surface.
    pub attach_distance: f64,
    /// deg, cup axis to surface normal.
    pub attach_max_tilt_deg: f64,
    /// m/s
    pub attach_max_speed: f64,
    /// rad/s: the cup's tilting rate (its angular speed across its axis; a roll about the
    /// axis leaves the lip flat and is not limited).
    pub attach_max_spin: f64,
    /// s
    pub vacuum_delay: f64,
    /// N
    pub pull_off: f64,
    /// N
    pub shear: f64,
    /// N·m
    pub peel: f64,
    /// s: the holding limits are judged against the mean of the joint's force and moment
    /// over this much simulated time, not a single solver substep's impulse (README,
    /// "Physics", cup loads).
    pub load_window: f64,
    pub friction: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimbSpec {
    pub name: String,
    /// hip yaw, hip pitch, knee
    pub worm: Vec<String>,
    /// three passive ankle joints, from the shank out
    pub ankle: Vec<String>,
    /// the cup link
    pub cup: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarSpec {
    pub link_suffix: String,
    pub count: usize,
    pub from: f64,
    pub to: f64,
    pub radius: f64,
}

impl SidecarFile {
    /// Every number of `[worm]`, `[ankle]` and `[cup]` within its physical bound
    /// ([`limits`]). Err names the file and the key.
    pub fn check(&self, sp: &Path) -> crate::error::Result<()> {
        let (w, a, c) = (&self.worm, &self.ankle, &self.cup);
        let table: [(&str, f64, Bound); 22] = [
            ("worm.speed_limit", w.speed_limit, limits::RATE),
            ("worm.drive_torque", w.drive_torque, limits::TORQUE),
            ("worm.hold_torque", w.hold_torque, limits::TORQUE),
            ("worm.stiffness", w.stiffness, limits::STIFFNESS),
            ("worm.damping", w.damping, limits::DAMPING),
            ("worm.armature", w.armature, limits::ARMATURE),
            (
                "worm.stall_error_deg",
                w.stall_error_deg,
                limits::THRESHOLD_DEG,
            ),
            ("ankle.stiffness", a.stiffness, limits::STIFFNESS),
            ("ankle.damping", a.damping, limits::DAMPING),
            (
                "ankle.brake_stiffness",
                a.brake_stiffness,
                limits::STIFFNESS,
            ),
            ("ankle.brake_damping", a.brake_damping, limits::DAMPING),
            ("ankle.brake_torque", a.brake_torque, limits::TORQUE),
            (
                "cup.attach_distance",
                c.attach_distance,
                limits::ATTACH_DISTANCE,
            ),
            (
                "cup.attach_max_tilt_deg",
                c.attach_max_tilt_deg,
                limits::THRESHOLD_DEG,
            ),
            ("cup.attach_max_speed", c.attach_max_speed, limits::SPEED),
            ("cup.attach_max_spin", c.attach_max_spin, limits::RATE),
            ("cup.vacuum_delay", c.vacuum_delay, limits::TIME),
            ("cup.pull_off", c.pull_off, limits::FORCE),
            ("cup.shear", c.shear, limits::FORCE),
            ("cup.peel", c.peel, limits::TORQUE),
            ("cup.load_window", c.load_window, limits::TIME),
            ("cup.friction", c.friction, limits::FRICTION),
        ];
        for (key, v, bound) in table {
            limits::check(sp, key, v, bound)?;
        }
        Ok(())
    }
}
