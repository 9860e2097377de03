//! `trilimb model`: the robot model, or forward kinematics of configurations.

use super::{Out, EXIT_BAD_INPUT, EXIT_PASS};
use crate::model::RobotModel;
use std::path::Path;

/// Largest `--fk` file read (bytes).
pub const MAX_FK_BYTES: u64 = 16 << 20;

/// rad, the largest joint angle `--fk` takes (past it an f64 angle has lost its
/// precision for the sine and cosine).
pub const MAX_FK_ANGLE: f64 = 1000.0;

/// One configuration of `trilimb model --fk`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FkConfig {
    name: String,
    #[serde(default)]
    q: std::collections::BTreeMap<String, f64>,
    #[serde(default)]
    base: Option<FkBase>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FkBase {
    xyz: [f64; 3],
    /// w, x, y, z
    wxyz: [f64; 4],
}

/// `trilimb model [MODEL] [--fk CONFIGS.json]`: prints the model, or the world pose of
/// every link for each configuration (JSON). 0 ok, 2 bad input, 3 output not written.
pub fn model(path: &Path, fk: Option<&Path>) -> u8 {
    let m = match RobotModel::load(path) {
        Ok(m) => m,
        Err(e) => {
            say!("error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let Some(fk) = fk else {
        let mut o = Out::default();
        o.print(&describe_model(&m));
        return o.finish(EXIT_PASS);
    };
    let bad = |loc: String, problem: String| {
        say!("error: bad input: {}: {loc}: {problem}", fk.display());
        EXIT_BAD_INPUT
    };
    let text = match crate::error::read_text(fk, MAX_FK_BYTES) {
        Ok(t) => t,
        Err(e) => {
            say!("error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let configs: Vec<FkConfig> = match serde_json::from_str(&text) {
        Ok(c) => c,
        Err(e) => return bad(format!("line {}", e.line()), e.to_string()),
    };
    let mut out = Vec::new();
    for (i, c) in configs.iter().enumerate() {
        let mut q = vec![0.0; m.joints.len()];
        for (name, v) in &c.q {
            let Some(j) = m.joint_id(name) else {
                return bad(
                    format!("[{i}].q.{name}"),
                    "no such joint in the model".into(),
                );
            };
            if !v.is_finite() || v.abs() > MAX_FK_ANGLE {
                return bad(
                    format!("[{i}].q.{name}"),
                    format!(
                        "angle must be finite and within ±{MAX_FK_ANGLE} rad, got {}",
                        crate::error::num::short(*v)
                    ),
                );
            }
            q[j] = *v;
        }
        let base = match &c.base {
            None => nalgebra::Isometry3::identity(),
            Some(b) => {
                // Scaled by its largest entry before it is normalised: the norm of
                // (1e300, 1e300, 0, 0) overflows to infinity, and dividing by it gives
                // (0, 0, 0, 0); scaled, any finite non-zero wxyz is one rotation.
                let largest = b.wxyz.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let w = b.wxyz.map(|v| if largest > 0.0 { v / largest } else { v });
                let quat = nalgebra::Quaternion::new(w[0], w[1], w[2], w[3]);
                let far = b
                    .xyz
                    .iter()
                    .any(|v| v.abs() > crate::scenario::limits::DISTANCE);
                if b.xyz.iter().chain(b.wxyz.iter()).any(|v| !v.is_finite())
                    || largest == 0.0
                    || far
                {
                    return bad(
                        format!("[{i}].base"),
                        format!(
                            "xyz must be finite and within ±{} m, wxyz finite and non-zero",
                            crate::scenario::limits::DISTANCE
                        ),
                    );
                }
                nalgebra::Isometry3::from_parts(
                    nalgebra::Translation3::from(nalgebra::Vector3::from(b.xyz)),
                    nalgebra::UnitQuaternion::from_quaternion(quat),
                )
            }
        };
        let poses = crate::kin::forward(&m, &base, &q);
        let links: serde_json::Map<String, serde_json::Value> = m
            .links
            .iter()
            .zip(&poses)
            .map(|(l, p)| {
                let t = p.translation.vector;
                let r = p.rotation.quaternion();
                (
                    l.name.clone(),
                    serde_json::json!({"xyz": [t.x, t.y, t.z], "wxyz": [r.w, r.i, r.j, r.k]}),
                )
            })
            .collect();
        out.push(serde_json::json!({"name": c.name, "links": links}));
    }
    let mut o = Out::default();
    o.line(&serde_json::to_string_pretty(&out).unwrap_or_default());
    o.finish(EXIT_PASS)
}

fn describe_model(m: &RobotModel) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "model '{}' ({}, {})",
        m.name,
        m.urdf_path.display(),
        m.sidecar_path.display()
    );
    let _ = writeln!(
        s,
        "links ({}), total mass {:.3} kg:",
        m.links.len(),
        m.total_mass()
    );
    for l in &m.links {
        let _ = writeln!(
            s,
            "  {:<22} {:>7.3} kg  com [{:.4}, {:.4}, {:.4}] m  {} collision shape(s)",
            l.name,
            l.mass,
            l.com.x,
            l.com.y,
            l.com.z,
            l.collision.len()
        );
    }
    let _ = writeln!(s, "joints ({}):", m.joints.len());
    for j in &m.joints {
        let _ = writeln!(
            s,
            "  {:<16} {:<6} {} -> {}  axis [{:.0}, {:.0}, {:.0}]  limits [{:.1}, {:.1}] deg  effort {} N·m  velocity {} rad/s",
            j.name,
            match j.drive {
                crate::model::JointDrive::Worm => "worm",
                crate::model::JointDrive::Ankle => "ankle",
            },
            m.links[j.parent].name,
            m.links[j.child].name,
            j.axis.x,
            j.axis.y,
            j.axis.z,
            j.lower.to_degrees(),
            j.upper.to_degrees(),
            j.effort,
            j.velocity
        );
    }
    let w = m.worm;
    let _ = writeln!(s, "worm actuators: speed {} rad/s, drive {} N·m, hold {} N·m, stiffness {} N·m/rad, damping {} N·m·s/rad, stall at {} deg", w.speed_limit, w.drive_torque, w.hold_torque, w.stiffness, w.damping, w.stall_error_deg);
    let a = m.ankle;
    let _ = writeln!(
        s,
        "ankles: spring {} N·m/rad, brake {} N·m/rad",
        a.stiffness, a.brake_stiffness
    );
    let c = m.cup;
    let _ = writeln!(s, "cups: radius {} m, pull-off {} N, shear {} N, peel {} N·m over {} s; attach within {} m, {} deg, {} m/s, after {} s", m.cup_geom.radius, c.pull_off, c.shear, c.peel, c.load_window, c.attach_distance, c.attach_max_tilt_deg, c.attach_max_speed, c.vacuum_delay);
    for l in &m.limbs {
        let _ = writeln!(
            s,
            "limb {}: worm {}, {}, {}; cup {}",
            l.name,
            m.joints[l.worm[0]].name,
            m.joints[l.worm[1]].name,
            m.joints[l.worm[2]].name,
            m.links[l.cup_link].name
        );
    }
    let _ = writeln!(s, "contact spheres: {}", m.contact_spheres.len());
    let map: Vec<String> = m
        .paper_joint_map
        .iter()
        .map(|(n, r)| format!("θ{n} = {}", ["hip yaw", "hip pitch", "knee"][*r]))
        .collect();
    let _ = writeln!(s, "paper joint map (moving limb): {}", map.join(", "));
    s
}
