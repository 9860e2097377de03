//! The bench's clearance against an independent computation: the oracle of
//! `tests/oracle` (closed-form point distances and a branch-and-bound over a surface,
//! sharing no code with `kin::distance` or parry), between the posed collision shapes of
//! the robot (the model's shapes at the snapshot's link poses) and each present obstacle
//! (its scenario shape at the snapshot's obstacle pose), at every 4th control tick, for every
//! obstacle shape, fixed and moving.

use nalgebra::Vector3;
use std::path::Path;
use trilimb::model::{RobotModel, ShapeKind};

mod oracle;
use trilimb::run::{run_observed, Event, RunObserver, RunOptions, Snapshot, WorldInfo};
use trilimb::scenario::{ObstacleShape, ObstacleSpec, Scenario};
use trilimb::verdict::{Metrics, Verdict};

/// The model primitive a scenario obstacle is.
fn obstacle_kind(s: &ObstacleSpec) -> ShapeKind {
    match s.shape {
        ObstacleShape::Sphere => ShapeKind::Sphere {
            radius: s.radius.unwrap(),
        },
        ObstacleShape::Capsule => ShapeKind::Capsule {
            radius: s.radius.unwrap(),
            length: s.length.unwrap(),
        },
        ObstacleShape::Box => {
            let z = s.size.unwrap();
            ShapeKind::Box {
                half: Vector3::new(z[0] / 2.0, z[1] / 2.0, z[2] / 2.0),
            }
        }
        ObstacleShape::Cylinder => ShapeKind::Cylinder {
            radius: s.radius.unwrap(),
            length: s.length.unwrap(),
        },
    }
}

/// m: the radius of a ball about the shape's origin that holds it.
fn bounding_radius(k: &ShapeKind) -> f64 {
    match k {
        ShapeKind::Sphere { radius } => *radius,
        ShapeKind::Capsule { radius, length } => radius + length / 2.0,
        ShapeKind::Box { half } => half.norm(),
        ShapeKind::Cylinder { radius, length } => radius.hypot(length / 2.0),
    }
}

/// Records, every 4th control tick with an obstacle present, the bench's clearance and the oracle's
/// interval for it.
struct Compare {
    pairs: Vec<(f64, f64, (f64, f64))>,
    ticks: u64,
}

impl RunObserver for Compare {
    fn start(&mut self, _: &RobotModel, _: &Scenario, _: &WorldInfo, _: &Snapshot, _: u64) {}
    fn tick(&mut self, model: &RobotModel, s: &Snapshot) {
        // Every 4th control tick (the oracle costs milliseconds a pair near a flat face).
        self.ticks += 1;
        if !self.ticks.is_multiple_of(4) {
            return;
        }
        // Every (link shape, obstacle) pair, nearest bounding balls first. A pair whose
        // bounding balls are farther apart than the nearest distance found so far cannot
        // hold the minimum, so the oracle skips it: the interval [min lo, min hi] over the
        // pairs it runs on still holds the true minimum (the skipped pairs' distances are
        // at least that far).
        let mut pairs = Vec::new();
        for o in s.obstacles.iter().filter(|o| o.present) {
            let kind = obstacle_kind(&o.spec);
            for (li, link) in model.links.iter().enumerate() {
                for c in &link.collision {
                    let pose = s.link_poses[li] * c.origin;
                    let apart = (pose.translation.vector - o.pose.translation.vector).norm()
                        - bounding_radius(&c.kind)
                        - bounding_radius(&kind);
                    pairs.push((apart, c.kind.clone(), pose, kind.clone(), o.pose));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut lo, mut hi) = (f64::INFINITY, f64::INFINITY);
        for (apart, a, pa, b, pb) in &pairs {
            if *apart >= hi {
                break;
            }
            let (l, h) = oracle::oracle(a, pa, b, pb, 1e-6, 200_000);
            lo = lo.min(l);
            hi = hi.min(h);
        }
        if hi.is_finite() {
            let bench = s.clearance.map(|c| c.distance).unwrap_or(f64::NAN);
            self.pairs.push((s.time, bench, (lo, hi)));
        }
    }
    fn event(&mut self, _: &Event) {}
    fn finish(&mut self, _: &Verdict, _: &Metrics, _: f64) {}
}

/// m: the most the bench's clearance is above the oracle's interval, the most it is
/// below, and the ticks compared, over a run of `text` as a scenario.
fn worst_disagreement(text: &str) -> (f64, f64, usize) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/clearance_check.toml");
    let sc = Scenario::parse(&path, text.to_string()).expect("scenario");
    let model = RobotModel::load(&sc.model_path).unwrap();
    let mut obs = Compare {
        pairs: Vec::new(),
        ticks: 0,
    };
    run_observed(&model, &sc, &RunOptions::default(), &mut obs);
    let above = obs
        .pairs
        .iter()
        .map(|(_, b, (_, hi))| b - hi)
        .fold(0.0, f64::max);
    let below = obs
        .pairs
        .iter()
        .map(|(_, b, (lo, _))| lo - b)
        .fold(0.0, f64::max);
    (above, below, obs.pairs.len())
}

/// The bench's clearance against the oracle on a 12 s `climb_wall_moving_obstacle` with
/// the obstacle `shape` (TOML lines), fixed and moving.
fn matches_the_oracle(shape: &str) {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/climb_wall_moving_obstacle.toml"),
    )
    .unwrap();
    let cut = base.find("[[obstacle]]").unwrap();
    let end = base.find("[criteria]").unwrap();
    for moving in [false, true] {
        let path = if moving {
            "path = [{ t = 0.0, xyz = [0.16, 0.12, 0.23] }, { t = 6.0, xyz = [0.16, -0.24, 0.23] }]\n"
        } else {
            ""
        };
        let obstacle = format!(
            "[[obstacle]]\nname = \"o\"\n{shape}\nrpy_deg = [20.0, 70.0, 10.0]\nspawn = 3.0\nxyz = [0.16, 0.12, 0.23]\n{path}\n"
        );
        let text = format!("{}{obstacle}{}", &base[..cut], &base[end..])
            .replace("duration = 40.0", "duration = 12.0");
        let (above, below, n) = worst_disagreement(&text);
        assert!(
            n > 125,
            "{shape} moving {moving}: only {n} sampled ticks with the obstacle"
        );
        // Never above the true distance, nor below it, beyond what the physics' f32
        // collider poses and the snapshot's link poses differ by (1.4 µm measured at
        // most; parry's capsule distances were off by millimetres here).
        eprintln!(
            "{shape} moving {moving}: {:.4} mm above, {:.4} mm below the oracle",
            above * 1e3,
            below * 1e3
        );
        assert!(
            above < 1e-5 && below < 1e-5,
            "{shape} moving {moving}: the bench reads up to {:.4} mm above and {:.4} mm below the oracle",
            above * 1e3,
            below * 1e3
        );
    }
}

#[test]
fn the_benchs_clearance_to_a_sphere_matches_the_oracle_fixed_and_moving() {
    matches_the_oracle("shape = \"sphere\"\nradius = 0.03");
}

#[test]
fn the_benchs_clearance_to_a_box_matches_the_oracle_fixed_and_moving() {
    matches_the_oracle("shape = \"box\"\nsize = [0.06, 0.03, 0.04]");
}

#[test]
fn the_benchs_clearance_to_a_capsule_matches_the_oracle_fixed_and_moving() {
    matches_the_oracle("shape = \"capsule\"\nradius = 0.015\nlength = 0.06");
}

#[test]
fn the_benchs_clearance_to_a_cylinder_matches_the_oracle_fixed_and_moving() {
    matches_the_oracle("shape = \"cylinder\"\nradius = 0.02\nlength = 0.05");
}
