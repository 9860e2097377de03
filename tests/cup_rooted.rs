//! The cup-rooted articulation (`[sim] articulation = "cup_rooted"`, issue 27): rebuilt
//! at every grip and release with nothing jumping, its cup loads (each held leg's root
//! wrench) balancing what is put on the robot, and bit-for-bit determinism.

use nalgebra::Vector3;
use std::path::Path;
use trilimb::model::RobotModel;
use trilimb::run::{run, EventKind, RunOptions, RunResult};
use trilimb::scenario::{Articulation, Scenario};
use trilimb::sim::{Sim, SimCommand, SimEvent};
use trilimb::verdict::Status;

/// m: largest link displacement at a rebuild. The physics is f32 (rapier's `Real`): one
/// unit in the last place is 3e-8 m at 0.3 m, and forward kinematics down a six-link leg
/// adds a few of them; 1e-9 m is below what the poses can hold.
const POSE_JUMP: f64 = 1e-6;
/// m/s and rad/s: largest link velocity change at a rebuild (a gripping cup's own stop
/// taken out).
const VELOCITY_JUMP: f64 = 1e-6;

fn load(name: &str, art: Articulation) -> (RobotModel, Scenario) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("worlds/{name}.toml"));
    let mut sc = Scenario::load(&path).expect("scenario loads");
    sc.sim.articulation = art;
    let model = RobotModel::load(&sc.model_path).expect("model loads");
    (model, sc)
}

fn switches(r: &RunResult) -> Vec<(f64, trilimb::sim::Switch)> {
    r.events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Sim(SimEvent::Rearticulated { switch }) => Some((e.time, *switch)),
            _ => None,
        })
        .collect()
}

fn continuity(name: &str, cup_events: usize) {
    let (model, sc) = load(name, Articulation::CupRooted);
    let r = run(&model, &sc, &RunOptions::default());
    assert_eq!(r.verdict.status, Status::Pass, "{name}: {:?}", r.verdict);
    let sw = switches(&r);
    assert_eq!(
        sw.len(),
        cup_events,
        "{name}: one rebuild per grip and release: {sw:?}"
    );
    for (t, s) in &sw {
        println!("{name} at {t:.3} s: {s:?}");
        assert!(
            s.position <= POSE_JUMP && s.rotation <= POSE_JUMP / 0.1,
            "{name} at {t:.3} s: links moved {:.2e} m, {:.2e} rad",
            s.position,
            s.rotation
        );
        assert!(
            s.velocity <= VELOCITY_JUMP && s.spin <= VELOCITY_JUMP / 0.1,
            "{name} at {t:.3} s: link velocities changed {:.2e} m/s, {:.2e} rad/s",
            s.velocity,
            s.spin
        );
    }
}

/// step_floor: cup a lets go (3.5 s) and grips again on the floor.
#[test]
fn step_floor_switches_carry_every_link_over() {
    continuity("step_floor", 2);
}

/// climb_wall: cup a lets go of the floor and grips the wall.
#[test]
fn climb_wall_switches_carry_every_link_over() {
    continuity("climb_wall", 2);
}

/// Zero gravity, a known force and torque on the body: the three cups' forces and moments
/// (each leg's root wrench) balance it, in the cup-rooted articulation as in the one
/// multibody.
#[test]
fn cup_loads_balance_a_load_on_the_body() {
    for art in [Articulation::Multibody, Articulation::CupRooted] {
        let (model, mut sc) = load("stand", art);
        sc.world.gravity = [0.0, 0.0, 0.0];
        let mut sim = Sim::new(&model, &sc);
        let (f, m) = (Vector3::new(5.0, 0.0, -10.0), Vector3::new(0.0, 2.0, 1.0));
        sim.queue(SimCommand::SetExternalForce {
            link: model.root,
            force: f,
            torque: m,
        });
        for _ in 0..500 {
            sim.step(&model);
        }
        let c = sim.base_pose(&model) * nalgebra::Point3::from(model.links[model.root].com);
        let (mut fs, mut ms) = (f, m + c.coords.cross(&f));
        for (i, cup) in sim.cups().iter().enumerate() {
            let (p, _) = sim.cup_face(&model, i);
            fs += cup.load.force;
            ms += cup.load.moment + p.cross(&cup.load.force);
        }
        assert!(
            fs.norm() < 0.01 && ms.norm() < 0.005,
            "{}: residual force {:.4} N, moment {:.4} N·m",
            art.name(),
            fs.norm(),
            ms.norm()
        );
    }
}

/// The same scenario and seed give the same run bit for bit, under each articulation.
#[test]
fn step_floor_is_deterministic_under_each_articulation() {
    for art in [Articulation::Multibody, Articulation::CupRooted] {
        let (model, sc) = load("step_floor", art);
        let a = run(&model, &sc, &RunOptions::default());
        let b = run(&model, &sc, &RunOptions::default());
        let bits = |r: &RunResult| -> Vec<u64> {
            r.trajectory.iter().flatten().map(|v| v.to_bits()).collect()
        };
        assert!(!a.trajectory.is_empty());
        assert_eq!(bits(&a), bits(&b), "{}: trajectories differ", art.name());
        assert_eq!(
            format!("{:?}", a.metrics.peak_cup_loads),
            format!("{:?}", b.metrics.peak_cup_loads),
            "{}",
            art.name()
        );
    }
}
