//! `kin::distance` against an oracle that shares no code with it or with parry
//! (`tests/oracle`: closed forms of a point's distance to a box, a cylinder, a segment
//! and a sphere, and a branch-and-bound over the surface of the other shape that proves
//! an interval [lo, hi] holding the true distance). Over 1,000 random poses
//! of every ordered pair of the four primitives, and the pose of issue 25 where parry
//! 0.31.1 reads 46.579 mm for 41.958 mm.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use trilimb::kin::distance::{distance, Convex, DISTANCE_TOLERANCE};
use trilimb::kin::shape::{shape_frame, shape_of};
use trilimb::model::ShapeKind;

mod oracle;
use oracle::oracle;

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    loop {
        let q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let n = q.iter().map(|x| x * x).sum::<f64>();
        if n > 1e-3 && n <= 1.0 {
            return UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                q[0], q[1], q[2], q[3],
            ));
        }
    }
}

fn random_shape(kind: usize, rng: &mut ChaCha8Rng) -> ShapeKind {
    let mut r = |lo: f64, hi: f64| rng.random_range(lo..hi);
    match kind {
        0 => ShapeKind::Sphere {
            radius: r(0.005, 0.04),
        },
        1 => ShapeKind::Box {
            half: Vector3::new(r(0.005, 0.05), r(0.005, 0.05), r(0.005, 0.05)),
        },
        2 => ShapeKind::Cylinder {
            radius: r(0.005, 0.04),
            length: r(0.01, 0.12),
        },
        _ => ShapeKind::Capsule {
            radius: r(0.005, 0.04),
            length: r(0.01, 0.12),
        },
    }
}

/// m: the oracle's interval width on the random poses.
const ORACLE_EPS: f64 = 1e-5;

const NAMES: [&str; 4] = ["sphere", "box", "cylinder", "capsule"];

/// The bench's distance (kin::distance) of two URDF-frame shapes.
fn ours(a: &ShapeKind, pa: &Isometry3<f64>, b: &ShapeKind, pb: &Isometry3<f64>) -> f64 {
    distance(
        &Convex::of(a),
        &(pa * shape_frame(a)),
        &Convex::of(b),
        &(pb * shape_frame(b)),
    )
}

/// parry 0.31.1's distance of the same shapes (f32).
fn parry(a: &ShapeKind, pa: &Isometry3<f64>, b: &ShapeKind, pb: &Isometry3<f64>) -> f64 {
    let g = trilimb::kin::convert::pose_to_glam;
    parry3d::query::distance(
        &g(&(pa * shape_frame(a))),
        shape_of(a).as_ref(),
        &g(&(pb * shape_frame(b))),
        shape_of(b).as_ref(),
    )
    .unwrap()
    .distance as f64
}

/// Two shapes at their poses, and the oracle's interval for their distance.
type Case = (
    ShapeKind,
    Isometry3<f64>,
    ShapeKind,
    Isometry3<f64>,
    (f64, f64),
);

/// Random poses of one ordered pair: B's centre at a random direction and distance from
/// A's, so that about a quarter overlap. Each: (shapes, poses, oracle interval).
fn cases(ka: usize, kb: usize, n: usize) -> Vec<Case> {
    let mut rng = ChaCha8Rng::seed_from_u64(2500 + 10 * ka as u64 + kb as u64);
    (0..n)
        .map(|_| {
            let (a, b) = (random_shape(ka, &mut rng), random_shape(kb, &mut rng));
            let pa = Isometry3::from_parts(Translation3::identity(), random_rotation(&mut rng));
            let dir = random_rotation(&mut rng) * Vector3::x();
            let reach = Convex::of(&a).bounding_radius() + Convex::of(&b).bounding_radius();
            let at = dir * rng.random_range(0.3 * reach..reach + 0.06);
            let pb = Isometry3::from_parts(Translation3::from(at), random_rotation(&mut rng));
            let o = oracle(&a, &pa, &b, &pb, ORACLE_EPS, 200_000);
            (a, pa, b, pb, o)
        })
        .collect()
}

#[test]
#[allow(clippy::needless_range_loop)]
fn every_pair_of_primitives_agrees_with_the_oracle_on_1000_random_poses() {
    for ka in 0..4 {
        for kb in 0..4 {
            let mut worst = 0.0f64;
            for (a, pa, b, pb, (lo, hi)) in cases(ka, kb, 1000) {
                assert!(hi - lo <= ORACLE_EPS, "oracle interval {lo}..{hi} too wide");
                let d = ours(&a, &pa, &b, &pb);
                // Never above the true distance (≤ hi), at most the tolerance below (≥ lo − tol).
                assert!(
                    d <= hi + 1e-9 && d >= lo - DISTANCE_TOLERANCE - 1e-9,
                    "{} {a:?} at {pa} – {} {b:?} at {pb}: {d} outside [{lo}, {hi}]",
                    NAMES[ka],
                    NAMES[kb]
                );
                worst = worst.max((d - hi).abs().max((d - lo).abs()));
            }
            eprintln!(
                "{:>8} – {:<8}: worst |ours − oracle| {:.3} µm",
                NAMES[ka],
                NAMES[kb],
                worst * 1e6
            );
        }
    }
}

/// The pose issue 25 gives, from `climb_wall_moving_obstacle` at 8.25 s (parry frames:
/// the cylinder along y).
fn issue_pose() -> (ShapeKind, Isometry3<f64>, ShapeKind, Isometry3<f64>) {
    let q = |x: f64, y: f64, z: f64, w: f64| {
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    };
    let cyl = ShapeKind::Cylinder {
        radius: 0.014,
        length: 0.1,
    };
    let cap = ShapeKind::Capsule {
        radius: 0.015,
        length: 0.06,
    };
    let parry_cyl = Isometry3::from_parts(
        Translation3::new(0.158744181, -0.000152482877, 0.129679986),
        q(0.696237677, 0.198467506, -0.222591194, 0.652929481),
    );
    let pcap = Isometry3::from_parts(
        Translation3::new(0.160000026, 0.0368885398, 0.225000024),
        q(
            0.0,
            std::f64::consts::FRAC_1_SQRT_2,
            0.0,
            std::f64::consts::FRAC_1_SQRT_2,
        ),
    );
    // URDF frame of the cylinder: its parry frame less the turn onto y.
    (
        cyl.clone(),
        parry_cyl * shape_frame(&cyl).inverse(),
        cap,
        pcap,
    )
}

#[test]
fn the_issue_pose_reads_41_958_mm() {
    let (a, pa, b, pb) = issue_pose();
    let (lo, hi) = oracle(&a, &pa, &b, &pb, 1e-8, 2_000_000);
    assert!(hi - lo < 1e-7, "{lo} {hi}");
    assert!(
        (lo * 1e3 - 41.958).abs() < 5e-4,
        "oracle {:.6} mm",
        lo * 1e3
    );
    let d = ours(&a, &pa, &b, &pb);
    assert!(
        d <= hi + 1e-9 && d >= lo - DISTANCE_TOLERANCE,
        "ours {:.6} mm",
        d * 1e3
    );
    // What parry reads there (the issue's figure), for the record.
    eprintln!(
        "oracle {:.4} mm, ours {:.4} mm, parry {:.4} mm",
        lo * 1e3,
        d * 1e3,
        parry(&a, &pa, &b, &pb) * 1e3
    );
}

/// Regenerates the table of `docs/results/2026-12-22-true-clearances.md`: parry 0.31.1's
/// error per pair against the oracle on the same random poses
/// (`cargo test --release --test distance_oracle -- --ignored --nocapture`).
#[test]
#[ignore]
#[allow(clippy::needless_range_loop)]
fn parry_errors_per_pair() {
    for ka in 0..4 {
        for kb in ka..4 {
            let (mut high, mut low, mut wrong) = (0.0f64, 0.0f64, 0);
            let list = cases(ka, kb, 2000);
            for (a, pa, b, pb, (lo, hi)) in &list {
                let d = parry(a, pa, b, pb);
                high = high.max(d - hi);
                low = low.max(lo - d);
                if d - hi > 1e-4 || lo - d > 1e-4 {
                    wrong += 1;
                }
            }
            println!(
                "| {} | {} | {:.3} | {:.3} | {} of {} |",
                NAMES[ka],
                NAMES[kb],
                high.max(0.0) * 1e3,
                low.max(0.0) * 1e3,
                wrong,
                list.len()
            );
        }
    }
}
