//! The validity and clearance checker: clearance lies in the oracle's interval
//! (`tests/oracle`, no code shared with `kin::distance` or parry) and equals the analytic
//! gap, the BVH search equals a brute-force loop, each kind of violation is rejected,
//! motion checks find the first invalid state.

mod oracle;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;
use trilimb::kin::check::{Checker, Environment, KnownObstacle};
use trilimb::kin::{self};
use trilimb::model::{RobotModel, ShapeKind};
use trilimb::scenario::Scenario;

fn setup() -> (RobotModel, Isometry3<f64>, Vec<f64>) {
    let sc =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml")).unwrap();
    let m = RobotModel::load(&sc.model_path).unwrap();
    let (base, q) = trilimb::kin::start_pose(&m, &sc.robot);
    (m, base, q)
}

fn floor() -> Vec<(Vector3<f64>, Vector3<f64>)> {
    vec![(Vector3::z(), Vector3::zeros())]
}

fn sphere(name: &str, r: f64, at: Vector3<f64>) -> KnownObstacle {
    KnownObstacle {
        velocity: nalgebra::Vector3::zeros(),
        name: name.into(),
        shape: kin::check::obstacle_shape(&ShapeKind::Sphere { radius: r }),
        pose: Isometry3::from_parts(Translation3::from(at), UnitQuaternion::identity()),
    }
}

#[test]
fn clearance_to_a_sphere_over_the_body_is_the_analytic_gap() {
    let (m, base, q) = setup();
    let c = Checker::new(&m);
    // The body cylinder's top is at base z + 0.0225; a 5 cm sphere 20 cm above the base.
    let env = Environment::new(
        floor(),
        vec![sphere(
            "s",
            0.05,
            base.translation.vector + Vector3::new(0.0, 0.0, 0.2),
        )],
    );
    let r = c.check(&base, &q, &env);
    assert!(r.valid(), "{r:?}");
    let cl = r.clearance.unwrap();
    assert_eq!(m.links[cl.link].name, "base_link");
    let expected = 0.2 - 0.05 - 0.0225;
    assert!(
        (cl.distance - expected).abs() < 1e-5,
        "{} vs {expected}",
        cl.distance
    );
}

#[test]
fn clearance_to_a_box_lies_in_the_oracles_interval_over_every_link_shape() {
    let (m, base, q) = setup();
    let c = Checker::new(&m);
    let rot = UnitQuaternion::from_euler_angles(0.3, 0.2, 0.9);
    let pose = Isometry3::from_parts(Translation3::new(0.25, 0.1, 0.15), rot);
    let kind = ShapeKind::Box {
        half: Vector3::new(0.03, 0.05, 0.02),
    };
    let env = Environment::new(
        floor(),
        vec![KnownObstacle {
            velocity: nalgebra::Vector3::zeros(),
            name: "b".into(),
            shape: kin::check::obstacle_shape(&kind),
            pose,
        }],
    );
    let r = c.check(&base, &q, &env);
    let poses = kin::forward(&m, &base, &q);
    let (mut lo, mut hi) = (f64::MAX, f64::MAX);
    for (li, l) in m.links.iter().enumerate() {
        for s in &l.collision {
            let (a, b) = oracle::oracle(
                &s.kind,
                &(poses[li] * s.origin),
                &kind,
                &pose,
                1e-7,
                1_000_000,
            );
            lo = lo.min(a);
            hi = hi.min(b);
        }
    }
    let d = r.clearance.unwrap().distance;
    assert!(
        d <= hi + 1e-12 && d >= lo - trilimb::kin::distance::DISTANCE_TOLERANCE,
        "{d} not in [{lo}, {hi}]"
    );
}

#[test]
fn bvh_search_over_a_thousand_obstacles_equals_brute_force() {
    let (m, base, q) = setup();
    let c = Checker::new(&m);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let obstacles: Vec<KnownObstacle> = (0..1000)
        .map(|i| {
            let at = Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(0.3..2.0),
            );
            sphere(&format!("o{i}"), rng.random_range(0.01..0.05), at)
        })
        .collect();
    let all = c
        .check(&base, &q, &Environment::new(floor(), obstacles.clone()))
        .clearance
        .unwrap();
    let brute = obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            (
                c.check(&base, &q, &Environment::new(floor(), vec![o.clone()]))
                    .clearance
                    .unwrap()
                    .distance,
                i,
            )
        })
        .fold((f64::MAX, 0), |a, b| if b.0 < a.0 { b } else { a });
    assert_eq!(all.obstacle, brute.1);
    assert!((all.distance - brute.0).abs() < 1e-12);
}

#[test]
fn each_kind_of_violation_is_rejected() {
    let (m, base, q) = setup();
    let c = Checker::new(&m);
    let env = Environment::new(floor(), vec![]);
    assert!(c.check(&base, &q, &env).valid());
    // Joint limit: hip pitch of limb a past +90°.
    let mut q1 = q.clone();
    q1[m.limbs[0].worm[1]] = 100f64.to_radians();
    assert_eq!(
        c.check(&base, &q1, &env).joint_limits,
        vec![m.limbs[0].worm[1]]
    );
    // Self-collision: limbs a and b turned toward each other (within the ±60° yaw limits the
    // legs' vertical planes never cross outside the body, so this pose also breaks limits).
    let mut q2 = q.clone();
    q2[m.limbs[0].worm[0]] = 95f64.to_radians();
    q2[m.limbs[1].worm[0]] = -95f64.to_radians();
    let r2 = c.check(&base, &q2, &env);
    assert_eq!(r2.self_collisions, vec![(0, 1)]);
    assert_eq!(
        r2.joint_limits,
        vec![m.limbs[0].worm[0], m.limbs[1].worm[0]]
    );
    // Surface: the body sunk into the floor.
    let low = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.01), base.rotation);
    assert!(c.check(&low, &q, &env).surface_collisions.contains(&m.root));
    // Obstacle: a sphere at the body's centre.
    let env2 = Environment::new(
        floor(),
        vec![sphere("inside", 0.02, base.translation.vector)],
    );
    let r = c.check(&base, &q, &env2);
    assert_eq!(r.obstacle_collisions, vec![(m.root, 0)]);
    assert_eq!(r.clearance.unwrap().distance, 0.0);
}

#[test]
fn motion_check_finds_the_first_invalid_state() {
    let (m, base, q) = setup();
    let c = Checker::new(&m);
    // Limb a's hip pitch swings from its stance to 80°; a sphere sits where its knee is
    // at 50°, part-way.
    let mut q_mid = q.clone();
    q_mid[m.limbs[0].worm[1]] = 50f64.to_radians();
    let knee = kin::forward(&m, &base, &q_mid)[m.joints[m.limbs[0].worm[2]].child]
        .translation
        .vector;
    let env = Environment::new(floor(), vec![sphere("on_the_way", 0.02, knee)]);
    let mut q_up = q.clone();
    q_up[m.limbs[0].worm[1]] = 80f64.to_radians();
    assert!(c.check(&base, &q, &env).valid());
    let err = *c
        .check_motion((&base, &q), (&base, &q_up), &env)
        .unwrap_err();
    assert!(
        err.0 > 0.0 && err.0 < 1.0,
        "collides part-way, at {}",
        err.0
    );
    assert!(!err.1.obstacle_collisions.is_empty());
    assert!(c.check_motion((&base, &q), (&base, &q), &env).is_ok());
}
