//! Forward kinematics against rapier and against hand-derived poses; stance IK keeps
//! cups fixed.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;
use trilimb::kin;
use trilimb::model::RobotModel;
use trilimb::scenario::Scenario;
use trilimb::sim::Sim;

fn model() -> RobotModel {
    RobotModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/three_limb.toml")).unwrap()
}

#[test]
fn forward_kinematics_matches_rapier_link_poses_after_settling() {
    let sc =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml")).unwrap();
    let m = RobotModel::load(&sc.model_path).unwrap();
    let mut sim = Sim::new(&m, &sc);
    for _ in 0..1000 {
        sim.step(&m);
    }
    let q: Vec<f64> = (0..m.joints.len()).map(|j| sim.joint(&m, j).q).collect();
    let fk = kin::forward(&m, &sim.base_pose(&m), &q);
    for (li, p) in fk.iter().enumerate() {
        let r = sim.link_pose(li);
        let dp = (p.translation.vector - r.translation.vector).norm();
        let da = p.rotation.angle_to(&r.rotation).to_degrees();
        assert!(dp <= 1e-4, "{}: {:.4} mm", m.links[li].name, dp * 1e3);
        assert!(da <= 0.05, "{}: {:.4} deg", m.links[li].name, da);
    }
}

#[test]
fn forward_kinematics_matches_hand_derived_poses() {
    let m = model();
    let a = m.limb_id("a").unwrap();
    let l = &m.limbs[a];
    let mut q = vec![0.0; m.joints.len()];
    let base = Isometry3::identity();
    // All zero: limb a points along +x; the cup face at 0.07 + 0.04 + 0.10 + 0.11 + 0.012.
    let (face, axis) = kin::cup_face(&m, &kin::forward(&m, &base, &q), l.cup_link);
    assert!(
        (face - Vector3::new(0.332, 0.0, 0.0)).norm() < 1e-9,
        "{face:?}"
    );
    assert!((axis - Vector3::x()).norm() < 1e-9);
    // Hip pitch +90°: the thigh straight up, the shank (knee 0) too.
    q[l.worm[1]] = std::f64::consts::FRAC_PI_2;
    let (face, axis) = kin::cup_face(&m, &kin::forward(&m, &base, &q), l.cup_link);
    assert!(
        (face - Vector3::new(0.11, 0.0, 0.222)).norm() < 1e-9,
        "{face:?}"
    );
    assert!((axis - Vector3::z()).norm() < 1e-9);
    // Knee −90° from there: the shank horizontal again, pointing outward.
    q[l.worm[2]] = -std::f64::consts::FRAC_PI_2;
    let (face, _) = kin::cup_face(&m, &kin::forward(&m, &base, &q), l.cup_link);
    assert!(
        (face - Vector3::new(0.11 + 0.122, 0.0, 0.1)).norm() < 1e-9,
        "{face:?}"
    );
    // Hip yaw +90° on limb b (azimuth 120°) turns it to azimuth 210°; a moved base moves it.
    // (The URDF stores 9 significant digits, hence 1e-9.)
    let b = &m.limbs[m.limb_id("b").unwrap()];
    let mut q = vec![0.0; m.joints.len()];
    q[b.worm[0]] = std::f64::consts::FRAC_PI_2;
    let base = Isometry3::from_parts(Translation3::new(1.0, 2.0, 3.0), UnitQuaternion::identity());
    let poses = kin::forward(&m, &base, &q);
    let hip = Vector3::new(
        0.07 * (120f64).to_radians().cos(),
        0.07 * (120f64).to_radians().sin(),
        0.0,
    );
    let dir = Vector3::new(
        (210f64).to_radians().cos(),
        (210f64).to_radians().sin(),
        0.0,
    );
    let (face, _) = kin::cup_face(&m, &poses, b.cup_link);
    assert!(
        (face - (Vector3::new(1.0, 2.0, 3.0) + hip + dir * 0.262)).norm() < 1e-9,
        "{face:?}"
    );
}

#[test]
fn stance_ik_keeps_every_cup_fixed_while_the_body_moves() {
    let m = model();
    let sc =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml")).unwrap();
    let (base0, q0) = trilimb::kin::start_pose(&m, &sc.robot);
    let poses0 = kin::forward(&m, &base0, &q0);
    let ankles: Vec<Vector3<f64>> = m
        .limbs
        .iter()
        .map(|l| poses0[l.cup_link].translation.vector)
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut q = q0.clone();
    for _ in 0..500 {
        let t = Vector3::new(
            rng.random_range(-0.03..0.03),
            rng.random_range(-0.03..0.03),
            rng.random_range(-0.015..0.015),
        );
        let r = UnitQuaternion::from_euler_angles(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.2..0.2),
        );
        let base = Isometry3::from_parts(
            Translation3::from(base0.translation.vector + t),
            r * base0.rotation,
        );
        for (li, l) in m.limbs.iter().enumerate() {
            let reference = l.worm.map(|j| q[j]);
            let s = kin::stance_ik(&m, li, &base, &ankles[li], &reference).expect("reachable");
            for (k, &j) in l.worm.iter().enumerate() {
                q[j] = s[k];
            }
        }
        let poses = kin::forward(&m, &base, &q);
        for (li, l) in m.limbs.iter().enumerate() {
            let ankle = poses[m.joints[l.ankle[0]].child].translation.vector;
            assert!(
                (ankle - ankles[li]).norm() <= 1e-9,
                "limb {} moved {:e} m",
                l.name,
                (ankle - ankles[li]).norm()
            );
        }
    }
}
