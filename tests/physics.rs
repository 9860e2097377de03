//! Unit-level physics behaviour: cup attach refusal, holding limits, ankle brakes,
//! worm self-locking, leg IK round trips.

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use std::path::Path;
use trilimb::kin;
use trilimb::model::RobotModel;
use trilimb::scenario::Scenario;
use trilimb::sim::{AttachBlocker, CupState, LoadKind, Sim, SimCommand, SimEvent};

fn stand() -> (RobotModel, Scenario) {
    let sc =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml")).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    (model, sc)
}

fn steps(sim: &mut Sim, model: &RobotModel, n: usize) {
    for _ in 0..n {
        sim.step(model);
    }
}

fn lost(sim: &Sim) -> Vec<(String, LoadKind, f64)> {
    sim.events()
        .iter()
        .filter_map(|(_, e)| match e {
            SimEvent::CupLost {
                limb, kind, load, ..
            } => Some((limb.clone(), *kind, *load)),
            _ => None,
        })
        .collect()
}

/// Pushes on cup `limb` with a constant world force (N) and torque (N·m).
fn load_cup(sim: &mut Sim, model: &RobotModel, limb: usize, f: Vector3<f64>, m: Vector3<f64>) {
    sim.queue(SimCommand::SetExternalForce {
        link: model.limbs[limb].cup_link,
        force: f,
        torque: m,
    });
}

#[test]
fn pull_off_over_the_limit_tears_the_cup_off() {
    let (model, sc) = stand();
    let mut sim = Sim::new(&model, &sc);
    load_cup(
        &mut sim,
        &model,
        0,
        Vector3::new(0.0, 0.0, 1.5 * model.cup.pull_off),
        Vector3::zeros(),
    );
    steps(&mut sim, &model, 50);
    let l = lost(&sim);
    assert!(
        l.iter()
            .any(|(limb, k, v)| limb == "a" && *k == LoadKind::PullOff && *v > model.cup.pull_off),
        "{l:?}"
    );
}

#[test]
fn pull_below_the_limit_holds() {
    let (model, sc) = stand();
    let mut sim = Sim::new(&model, &sc);
    load_cup(
        &mut sim,
        &model,
        0,
        Vector3::new(0.0, 0.0, 0.5 * model.cup.pull_off),
        Vector3::zeros(),
    );
    steps(&mut sim, &model, 200);
    assert!(lost(&sim).is_empty(), "{:?}", lost(&sim));
    assert!(
        sim.cups()[0].peak.pull > 0.3 * model.cup.pull_off,
        "pull {:.1} N",
        sim.cups()[0].peak.pull
    );
}

#[test]
fn shear_over_the_limit_tears_the_cup_off() {
    let (model, sc) = stand();
    let mut sim = Sim::new(&model, &sc);
    load_cup(
        &mut sim,
        &model,
        0,
        Vector3::new(0.0, 3.0 * model.cup.shear, 0.0),
        Vector3::zeros(),
    );
    steps(&mut sim, &model, 50);
    let l = lost(&sim);
    assert!(
        l.iter()
            .any(|(limb, k, _)| limb == "a" && *k == LoadKind::Shear),
        "{l:?}"
    );
}

#[test]
fn peel_moment_over_the_limit_tears_the_cup_off() {
    let (model, sc) = stand();
    let mut sim = Sim::new(&model, &sc);
    load_cup(
        &mut sim,
        &model,
        0,
        Vector3::zeros(),
        Vector3::new(0.0, 3.0 * model.cup.peel, 0.0),
    );
    steps(&mut sim, &model, 50);
    let l = lost(&sim);
    assert!(
        l.iter()
            .any(|(limb, k, _)| limb == "a" && *k == LoadKind::Peel),
        "{l:?}"
    );
}

#[test]
fn ankle_brakes_engage_with_two_cups_and_release_with_three() {
    let (model, sc) = stand();
    let mut sim = Sim::new(&model, &sc);
    let braked = |sim: &Sim, l: usize| sim.servo(model.limbs[l].ankle[0]).braked;
    assert!(
        !(braked(&sim, 0) || braked(&sim, 1) || braked(&sim, 2)),
        "three cups: all free"
    );
    sim.queue(SimCommand::ReleaseCup(0));
    // The command takes effect at the start of the next step.
    steps(&mut sim, &model, 1);
    assert!(
        !braked(&sim, 0) && braked(&sim, 1) && braked(&sim, 2),
        "two cups hold: their ankles brake"
    );
    // The released cup is still flush and at rest: switching the vacuum on re-attaches it.
    sim.queue(SimCommand::ArmCup(0));
    for _ in 0..100 {
        steps(&mut sim, &model, 10);
    }
    assert!(
        matches!(sim.cups()[0].state, CupState::Attached { .. }),
        "{:?}",
        sim.cups()[0].state
    );
    assert!(
        !(braked(&sim, 0) || braked(&sim, 1) || braked(&sim, 2)),
        "three cups again: all free"
    );
}

#[test]
fn cup_attach_is_refused_when_too_far_or_moving() {
    let (model, mut sc) = stand();
    // Two cups and no gravity: the body stays put while limb a moves.
    sc.robot.attached = Some(vec!["b".into(), "c".into()]);
    sc.world.gravity = [0.0, 0.0, 0.0];
    let mut sim = Sim::new(&model, &sc);
    // Lift limb a: the hip pitch up by 10 degrees.
    let mut q: Vec<f64> = (0..model.joints.len())
        .map(|j| sim.servo(j).command)
        .collect();
    q[model.limbs[0].worm[1]] += 10f64.to_radians();
    sim.queue(SimCommand::WormTargets(q.clone()));
    steps(&mut sim, &model, 20);
    let moving = sim.attach_check(&model, 0).unwrap_err();
    assert!(matches!(moving, AttachBlocker::Moving { .. }), "{moving}");
    steps(&mut sim, &model, 600);
    let far = sim.attach_check(&model, 0).unwrap_err();
    assert!(
        matches!(&far, AttachBlocker::TooFar { surface, .. } if surface == "floor"),
        "{far}"
    );
    sim.queue(SimCommand::ArmCup(0));
    for _ in 0..50 {
        steps(&mut sim, &model, 10);
    }
    assert_eq!(sim.cups()[0].state, CupState::Armed);
}

#[test]
fn worm_joint_does_not_back_drive_under_a_load_below_its_hold_torque() {
    let (model, mut sc) = stand();
    sc.robot.attached = Some(vec!["b".into(), "c".into()]);
    sc.world.gravity = [0.0, 0.0, 0.0];
    let mut sim = Sim::new(&model, &sc);
    let knee = model.limbs[0].worm[2];
    let q0 = sim.joint(&model, knee).q;
    // A 40 N push at the free cup, about 0.11 m from the knee: ~4 N·m, below the hold torque.
    load_cup(
        &mut sim,
        &model,
        0,
        Vector3::new(40.0, 0.0, 0.0),
        Vector3::zeros(),
    );
    steps(&mut sim, &model, 1000);
    let q1 = sim.joint(&model, knee).q;
    assert!(
        (q1 - q0).abs() < 0.01,
        "knee moved {:.3} deg",
        (q1 - q0).to_degrees()
    );
    assert!(!sim.servo(knee).stalled);
}

#[test]
fn leg_ik_round_trips_forward_kinematics() {
    let (model, _) = stand();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    for _ in 0..2000 {
        let limb = rng.random_range(0..3);
        let l = &model.limbs[limb];
        let mut q = vec![0.0; model.joints.len()];
        for &j in &l.worm {
            let jt = &model.joints[j];
            q[j] = rng.random_range(jt.lower..jt.upper);
        }
        let poses = kin::forward(&model, &Isometry3::identity(), &q);
        let ankle = poses[model.joints[l.ankle[0]].child].translation.vector;
        let sols = kin::leg_ik_all(&model, limb, &ankle).expect("reachable by construction");
        let found = sols
            .iter()
            .any(|s| s.within_limits && (0..3).all(|k| (s.q[k] - q[l.worm[k]]).abs() < 1e-6));
        assert!(
            found,
            "limb {limb} q {:?} not among {sols:?}",
            l.worm.map(|j| q[j])
        );
        for s in sols {
            let mut q2 = q.clone();
            for k in 0..3 {
                q2[l.worm[k]] = s.q[k];
            }
            let p2 = kin::forward(&model, &Isometry3::identity(), &q2)
                [model.joints[l.ankle[0]].child]
                .translation
                .vector;
            assert!(
                (p2 - ankle).norm() < 1e-9,
                "solution misses by {:e} m",
                (p2 - ankle).norm()
            );
        }
        checked += 1;
    }
    assert_eq!(checked, 2000);
}

#[test]
fn leg_ik_reports_an_unreachable_target() {
    let (model, _) = stand();
    let far = Vector3::new(1.0, 0.0, 0.0);
    assert!(matches!(
        kin::leg_ik_all(&model, 0, &far),
        Err(kin::IkFailure::OutOfReach { .. })
    ));
}

#[test]
fn cup_reads_an_applied_moment() {
    // Zero gravity, a known moment about a horizontal axis on cup a: the cup's peel reading
    // must match it (most of it flows straight into that cup's own joint).
    let (model, mut sc) = stand();
    sc.world.gravity = [0.0, 0.0, 0.0];
    let mut sim = Sim::new(&model, &sc);
    load_cup(
        &mut sim,
        &model,
        0,
        Vector3::zeros(),
        Vector3::new(0.0, 2.0, 0.0),
    );
    steps(&mut sim, &model, 500);
    let peel = sim.cups()[0].load.peel;
    assert!(
        (peel - 2.0).abs() < 0.25,
        "read {peel:.3} N·m for an applied 2 N·m"
    );
}

#[test]
fn cup_attach_is_refused_when_misaligned() {
    let (model, mut sc) = stand();
    sc.robot.attached = Some(vec!["b".into(), "c".into()]);
    sc.world.gravity = [0.0, 0.0, 0.0];
    let mut sim = Sim::new(&model, &sc);
    // Raise limb a's ankle by 2 mm (within the attach distance): off the floor, its sprung
    // ankle turns the cup back toward the shank axis, 10 degrees from flush in this stance.
    let base = sim.base_pose(&model);
    let ankle =
        sim.link_pose(model.limbs[0].cup_link).translation.vector + Vector3::new(0.0, 0.0, 0.002);
    let local = base
        .inverse_transform_point(&nalgebra::Point3::from(ankle))
        .coords;
    let l = &model.limbs[0];
    let reference = l.worm.map(|j| sim.servo(j).command);
    let q_leg = kin::leg_ik(&model, 0, &local, &reference).unwrap();
    let mut q: Vec<f64> = (0..model.joints.len())
        .map(|j| sim.servo(j).command)
        .collect();
    for (k, &j) in l.worm.iter().enumerate() {
        q[j] = q_leg[k];
    }
    sim.queue(SimCommand::WormTargets(q.clone()));
    steps(&mut sim, &model, 3000);
    let why = sim.attach_check(&model, 0).unwrap_err();
    assert!(matches!(why, AttachBlocker::Tilted { .. }), "{why}");
}
