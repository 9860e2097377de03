//! The bench's clearance against an independent computation: parry distances between the
//! posed collision shapes of the robot (the model's shapes at the snapshot's link poses)
//! and each present obstacle (its scenario shape at the snapshot's obstacle pose), at
//! every control tick, for every obstacle shape, fixed and moving.

use nalgebra::{Isometry3, Vector3};
use std::path::Path;
use trilimb::kin::convert::pose_to_glam;
use trilimb::kin::shape::{shape_frame, shape_of};
use trilimb::model::{RobotModel, ShapeKind};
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

/// Records, every tick with an obstacle present, the bench's clearance and the
/// independent one.
struct Compare {
    pairs: Vec<(f64, f64, f64)>,
}

impl RunObserver for Compare {
    fn start(&mut self, _: &RobotModel, _: &Scenario, _: &WorldInfo, _: &Snapshot, _: u64) {}
    fn tick(&mut self, model: &RobotModel, s: &Snapshot) {
        let mut best = f64::INFINITY;
        for o in s.obstacles.iter().filter(|o| o.present) {
            let kind = obstacle_kind(&o.spec);
            let oshape = shape_of(&kind);
            let opose = pose_to_glam(&(o.pose * shape_frame(&kind)));
            for (li, link) in model.links.iter().enumerate() {
                for c in &link.collision {
                    let pose: Isometry3<f64> = s.link_poses[li] * c.origin * shape_frame(&c.kind);
                    let d = parry3d::query::distance(
                        &pose_to_glam(&pose),
                        shape_of(&c.kind).as_ref(),
                        &opose,
                        oshape.as_ref(),
                    )
                    .unwrap()
                    .distance as f64;
                    best = best.min(d);
                }
            }
        }
        if best.is_finite() {
            let bench = s.clearance.map(|c| c.distance).unwrap_or(f64::NAN);
            self.pairs.push((s.time, bench, best));
        }
    }
    fn event(&mut self, _: &Event) {}
    fn finish(&mut self, _: &Verdict, _: &Metrics, _: f64) {}
}

/// The largest |bench − independent| clearance (m) over a run of `text` as a scenario.
fn worst_disagreement(text: &str) -> (f64, usize) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/clearance_check.toml");
    let sc = Scenario::parse(&path, text.to_string()).expect("scenario");
    let model = RobotModel::load(&sc.model_path).unwrap();
    let mut obs = Compare { pairs: Vec::new() };
    run_observed(&model, &sc, &RunOptions::default(), &mut obs);
    let worst = obs
        .pairs
        .iter()
        .map(|(_, a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    (worst, obs.pairs.len())
}

#[test]
fn the_benchs_clearance_matches_the_posed_shapes_for_every_shape_fixed_and_moving() {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/climb_wall_moving_obstacle.toml"),
    )
    .unwrap();
    let cut = base.find("[[obstacle]]").unwrap();
    let end = base.find("[criteria]").unwrap();
    let shapes = [
        "shape = \"sphere\"\nradius = 0.03",
        "shape = \"box\"\nsize = [0.06, 0.03, 0.04]",
        "shape = \"capsule\"\nradius = 0.015\nlength = 0.06",
        "shape = \"cylinder\"\nradius = 0.02\nlength = 0.05",
    ];
    for shape in shapes {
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
            let (worst, n) = worst_disagreement(&text);
            assert!(
                n > 500,
                "{shape} moving {moving}: only {n} ticks with the obstacle"
            );
            assert!(
                worst < 1e-4,
                "{shape} moving {moving}: bench and posed shapes differ by {:.3} mm",
                worst * 1e3
            );
        }
    }
}
