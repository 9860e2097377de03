//! Paths are checked between their poses (issue 25, SPEC §5.6): a motion whose poses are
//! clear but that clips an obstacle between them is refused by the checker and aborted
//! by the GA, and the paths the GAs and RRT-Connect return on `reach_dynamic` keep their
//! clearance at a dense resampling of their motion, measured with the oracle's closed-form
//! point distance (`tests/oracle`), no code shared with the bench's distance routine.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use trilimb::kin::check::{obstacle_shape, Checker, Environment, KnownObstacle, Moving};
use trilimb::kin::{self};
use trilimb::model::{RobotModel, ShapeKind};
use trilimb::plan::progressive_ga::{plan_phase_with, Evaluator, GaParams, ReachTask, VsParams};
use trilimb::plan::rrt_connect::{rrt_connect, shortcut, RrtParams, Space};
use trilimb::plan::Termination;
use trilimb::scenario::Scenario;

mod oracle;

fn load(world: &str) -> (Scenario, RobotModel, Isometry3<f64>, Vec<f64>) {
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(world)).unwrap();
    let m = RobotModel::load(&sc.model_path).unwrap();
    let (base, q) = kin::start_pose(&m, &sc.robot);
    (sc, m, base, q)
}

fn ball(at: Vector3<f64>, r: f64) -> KnownObstacle {
    KnownObstacle {
        velocity: Vector3::zeros(),
        name: "ball".into(),
        shape: obstacle_shape(&ShapeKind::Sphere { radius: r }),
        pose: Isometry3::translation(at.x, at.y, at.z),
    }
}

/// m from the point `p` to the robot's collision shapes at `poses` (the oracle's closed
/// forms), over the links `links`.
fn robot_distance(
    m: &RobotModel,
    poses: &[Isometry3<f64>],
    links: &[usize],
    p: &Vector3<f64>,
) -> f64 {
    let mut best = f64::INFINITY;
    for &li in links {
        for s in &m.links[li].collision {
            best = best.min(oracle::point_distance(&s.kind, &(poses[li] * s.origin), p));
        }
    }
    best
}

/// Points on a link shape's surface (its own frame), with their outward normals.
fn surface_points(kind: &ShapeKind) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let mut out = Vec::new();
    match kind {
        ShapeKind::Cylinder { radius, length } => {
            for i in 0..72 {
                let a = std::f64::consts::TAU * i as f64 / 72.0;
                let n = Vector3::new(a.cos(), a.sin(), 0.0);
                for k in 1..10 {
                    let z = -length / 2.0 + length * k as f64 / 10.0;
                    out.push((n * *radius + Vector3::z() * z, n));
                }
                for z in [-1.0, 1.0] {
                    out.push((
                        n * (radius * 0.9) + Vector3::z() * (z * length / 2.0),
                        Vector3::z() * z,
                    ));
                }
            }
        }
        ShapeKind::Box { half } => {
            for k in 0..3 {
                for sign in [-1.0, 1.0] {
                    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                    for a in -5..=5 {
                        for b in -5..=5 {
                            let mut p = Vector3::zeros();
                            p[k] = sign * half[k];
                            p[i] = half[i] * a as f64 / 5.5;
                            p[j] = half[j] * b as f64 / 5.5;
                            let mut n = Vector3::zeros();
                            n[k] = sign;
                            out.push((p, n));
                        }
                    }
                }
            }
        }
        _ => {}
    }
    out
}

/// m: the ball that clips the motion from `qa` to `qb` (body at `base`) halfway: a point
/// 0.2 mm inside one of the moving limb's shapes at the middle pose, with a 0.1 mm ball,
/// chosen where the robot at both end poses is farthest from it. Returns the ball's
/// centre and the robot's clearance to the ball at the end poses.
fn clipping_ball(
    m: &RobotModel,
    base: &Isometry3<f64>,
    qa: &[f64],
    qb: &[f64],
    limb: usize,
) -> (Vector3<f64>, f64) {
    let mid: Vec<f64> = qa.iter().zip(qb).map(|(a, b)| 0.5 * (a + b)).collect();
    let (pm, pa, pb) = (
        kin::forward(m, base, &mid),
        kin::forward(m, base, qa),
        kin::forward(m, base, qb),
    );
    let all: Vec<usize> = (0..m.links.len()).collect();
    let moving = Moving::limb(m, limb);
    let mut best = (Vector3::zeros(), f64::NEG_INFINITY);
    for li in (0..m.links.len()).filter(|&l| moving.0[l]) {
        for s in &m.links[li].collision {
            let frame = pm[li] * s.origin;
            for (p, n) in surface_points(&s.kind) {
                let inside = (frame * Point3::from(p - n * 2e-4)).coords;
                assert!(oracle::point_distance(&s.kind, &frame, &inside) < 1e-12);
                let ends = robot_distance(m, &pa, &all, &inside)
                    .min(robot_distance(m, &pb, &all, &inside));
                if ends > best.1 {
                    best = (inside, ends);
                }
            }
        }
    }
    (best.0, best.1 - 1e-4)
}

/// The stand pose's limb a hip pitch turned by `deg` the way that lifts the cup.
fn lifted(m: &RobotModel, base: &Isometry3<f64>, q: &[f64], deg: f64) -> (Vec<f64>, f64) {
    let face = |q: &[f64]| {
        kin::cup_face(m, &kin::forward(m, base, q), m.limbs[0].cup_link)
            .0
            .z
    };
    let j = m.limbs[0].worm[1];
    for sign in [1.0, -1.0] {
        let mut qb = q.to_vec();
        qb[j] += sign * deg.to_radians();
        if face(&qb) > face(q) + 1e-3 {
            return (qb, sign);
        }
    }
    panic!("neither way lifts the cup");
}

#[test]
fn the_checker_refuses_a_motion_that_clips_a_ball_between_its_clear_poses() {
    let (_, m, base, q) = load("worlds/stand.toml");
    let c = Checker::new(&m);
    let (qb, _) = lifted(&m, &base, &q, 3.0);
    let (at, ends) = clipping_ball(&m, &base, &q, &qb, 0);
    assert!(ends > 2e-4, "no point clear at both ends: {ends}");
    let env = Environment::new(vec![(Vector3::z(), Vector3::zeros())], vec![ball(at, 1e-4)]);
    // Checked only at its poses, as before, the motion passes.
    assert!(c.check(&base, &q, &env).valid() && c.check(&base, &qb, &env).valid());
    let (s, report) = *c.check_motion((&base, &q), (&base, &qb), &env).unwrap_err();
    assert!(s > 0.0 && s < 1.0, "refused part-way, at {s}");
    assert!(
        report.margin <= 0.0 || !report.obstacle_collisions.is_empty(),
        "{report:?}"
    );
    // Without the ball it passes.
    let free = Environment::new(vec![(Vector3::z(), Vector3::zeros())], vec![]);
    assert!(c.check_motion((&base, &q), (&base, &qb), &free).is_ok());
}

#[test]
fn the_ga_aborts_a_step_that_clips_a_ball_between_its_clear_poses() {
    let (_, m, base, q) = load("worlds/stand.toml");
    let p = GaParams {
        step_deg: 3.0,
        min_step_deg: 3.0,
        ..GaParams::default()
    };
    let task = ReachTask {
        limb: 0,
        target: Vector3::new(0.17, 0.03, 0.12),
        tolerance: 0.005,
        balance_margin: 0.06,
        planes: vec![(Vector3::z(), Vector3::zeros())],
        support: None,
    };
    let (qb, sign) = lifted(&m, &base, &q, 3.0);
    let (at, ends) = clipping_ball(&m, &base, &q, &qb, 0);
    assert!(ends > 2e-4, "no point clear at both ends: {ends}");
    let gene = [0, sign as i8, 0];
    for clearance in [None, Some(VsParams::default().clearance)] {
        let mut ev = Evaluator::new(&m, &task, &p, &[ball(at, 1e-4)], clearance, &base, &q);
        assert!((ev.eps - 3f64.to_radians()).abs() < 1e-12);
        let e = ev.eval(&gene);
        assert_eq!(
            e.aborted_at,
            Some(0),
            "{clearance:?}: the clipping step is aborted"
        );
        // The same step without the ball is not.
        let mut free = Evaluator::new(&m, &task, &p, &[], clearance, &base, &q);
        assert_eq!(free.eval(&gene).aborted_at, None);
    }
}

/// m: the smallest oracle clearance from `ball` to limb `limb`'s links along the straight
/// joint motions between `path`'s configurations (active joints), at `n` samples per edge.
fn dense_clearance(
    m: &RobotModel,
    base: &Isometry3<f64>,
    q: &[f64],
    path: &[[f64; 3]],
    ball: (Vector3<f64>, f64),
    n: usize,
) -> f64 {
    let worm = m.limbs[0].worm;
    let moving = Moving::limb(m, 0);
    let links: Vec<usize> = (0..m.links.len()).filter(|&l| moving.0[l]).collect();
    let mut qq = q.to_vec();
    for &j in &m.limbs[0].ankle {
        qq[j] = 0.0;
    }
    let mut best = f64::INFINITY;
    for w in path.windows(2) {
        for i in 0..=n {
            let u = i as f64 / n as f64;
            for k in 0..3 {
                qq[worm[k]] = w[0][k] + (w[1][k] - w[0][k]) * u;
            }
            let poses = kin::forward(m, base, &qq);
            best = best.min(robot_distance(m, &poses, &links, &ball.0) - ball.1);
        }
    }
    best
}

/// The reach_dynamic scene: model, start pose, task, GA parameters, the ball (centre, m).
type Scene = (
    RobotModel,
    Isometry3<f64>,
    Vec<f64>,
    ReachTask,
    GaParams,
    (Vector3<f64>, f64),
);

fn reach_dynamic() -> Scene {
    let (sc, m, base, q) = load("worlds/reach_dynamic.toml");
    let reach = sc.task.reach.as_ref().unwrap();
    let task = ReachTask {
        limb: 0,
        target: Vector3::from(reach.target),
        tolerance: reach.tolerance,
        balance_margin: 0.06,
        planes: vec![(Vector3::z(), Vector3::zeros())],
        support: None,
    };
    let o = &sc.obstacles[0];
    let ball = (Vector3::from(o.xyz), o.radius.unwrap());
    let p = trilimb::plan::config::PlannerConfig::of(&sc).unwrap().ga;
    (m, base, q, task, p, ball)
}

#[test]
fn ga_paths_on_reach_dynamic_keep_clear_of_the_ball_on_a_dense_resampling() {
    let (m, base, q, task, p, b) = reach_dynamic();
    let known = [ball(b.0, b.1)];
    let start = m.limbs[0].worm.map(|j| q[j]);
    let mut nearest = f64::INFINITY;
    for vs in [None, Some(VsParams::default())] {
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(7000 + seed);
            let plan = plan_phase_with(
                &m,
                &task,
                &p,
                vs.as_ref(),
                &known,
                false,
                &base,
                &q,
                0,
                &mut rng,
                &Termination::default(),
            );
            let mut path = vec![start];
            path.extend(plan.path.iter().copied());
            let d = dense_clearance(&m, &base, &q, &path, b, 400);
            assert!(
                d > 0.0,
                "{vs:?} seed {seed}: {:.4} mm from the ball",
                d * 1e3
            );
            nearest = nearest.min(d);
        }
    }
    // The paths do pass near the ball (the check is not vacuous).
    assert!(nearest < 0.02, "nearest {:.1} mm", nearest * 1e3);
}

#[test]
fn rrt_paths_on_reach_dynamic_keep_their_clearance_on_a_dense_resampling() {
    let (m, base, q, task, _, b) = reach_dynamic();
    let c = Checker::new(&m);
    let env = Environment::new(task.planes.clone(), vec![ball(b.0, b.1)]);
    let p = RrtParams::default();
    let limb = &m.limbs[0];
    let moving = Moving::limb(&m, 0);
    let mut qq = q.clone();
    for &j in &limb.ankle {
        qq[j] = 0.0;
    }
    let margin = |c3: &[f64; 3]| {
        let mut x = qq.clone();
        for (&j, v) in limb.worm.iter().zip(c3) {
            x[j] = *v;
        }
        let poses = kin::forward(&m, &base, &x);
        let r = c.check_moving(&poses, &x, &env, Some(&moving));
        if !r.valid() {
            return -1.0;
        }
        r.margin.min(r.moving_clearance - p.clearance)
    };
    let space = Space {
        margin: &margin,
        lever: limb.worm.map(|j| c.motion_bound().lever[j]),
    };
    let start = limb.worm.map(|j| q[j]);
    // The goal: where a VSGA phase toward the target ends, beyond the ball.
    let ga = trilimb::plan::config::PlannerConfig::of(&load("worlds/reach_dynamic.toml").0)
        .unwrap()
        .ga;
    let vs = VsParams::default();
    let known = [ball(b.0, b.1)];
    let mut rng = ChaCha8Rng::seed_from_u64(7099);
    let goal = *plan_phase_with(
        &m,
        &task,
        &ga,
        Some(&vs),
        &known,
        false,
        &base,
        &q,
        0,
        &mut rng,
        &Termination::default(),
    )
    .path
    .last()
    .unwrap();
    assert!(space.valid(&goal));
    let lo = limb.worm.map(|j| m.joints[j].lower);
    let hi = limb.worm.map(|j| m.joints[j].upper);
    for seed in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(7100 + seed);
        let path = rrt_connect(
            start,
            goal,
            (lo, hi),
            &space,
            &p,
            &mut rng,
            &Termination::default(),
        )
        .expect("a path");
        let path = shortcut(
            path,
            p.shortcut_iterations,
            &space,
            &mut rng,
            &Termination::default(),
        );
        let d = dense_clearance(&m, &base, &q, &path, b, 2000);
        assert!(
            d >= p.clearance - 1e-9,
            "seed {seed}: {:.4} mm from the ball",
            d * 1e3
        );
    }
}

#[test]
fn no_robot_point_travels_farther_than_the_motion_bound() {
    use rand::Rng;
    let (_, m, base, q) = load("worlds/stand.toml");
    let bound = trilimb::kin::motion::MotionBound::new(&m);
    let mut rng = ChaCha8Rng::seed_from_u64(7200);
    let mut tightest: f64 = 0.0;
    for _ in 0..20 {
        let qb: Vec<f64> = m
            .joints
            .iter()
            .zip(&q)
            .map(|(j, v)| (v + rng.random_range(-0.3..0.3)).clamp(j.lower, j.upper))
            .collect();
        let bb = Isometry3::from_parts(
            nalgebra::Translation3::from(
                base.translation.vector
                    + Vector3::new(0.01, -0.02, 0.005) * rng.random_range(0.0..1.0),
            ),
            base.rotation
                * nalgebra::UnitQuaternion::from_euler_angles(
                    0.0,
                    0.05,
                    rng.random_range(-0.2..0.2),
                ),
        );
        let d = bound.straight((&base, &q), (&bb, &qb));
        // Path length of every surface point of every link shape, by 200 chords (a lower
        // bound of each point's path length).
        let n = 200;
        let mut longest: f64 = 0.0;
        let mut prev: Option<Vec<Isometry3<f64>>> = None;
        let mut travelled: Vec<f64> = Vec::new();
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let qs: Vec<f64> = q.iter().zip(&qb).map(|(a, b)| a + (b - a) * s).collect();
            let poses = kin::forward(&m, &base.lerp_slerp(&bb, s), &qs);
            if let Some(p0) = &prev {
                let mut k = 0;
                for (li, l) in m.links.iter().enumerate() {
                    for sh in &l.collision {
                        for (pt, _) in surface_points(&sh.kind) {
                            let a = p0[li] * sh.origin * Point3::from(pt);
                            let b = poses[li] * sh.origin * Point3::from(pt);
                            if travelled.len() <= k {
                                travelled.push(0.0);
                            }
                            travelled[k] += (b - a).norm();
                            k += 1;
                        }
                    }
                }
            }
            prev = Some(poses);
        }
        for t in travelled {
            longest = longest.max(t);
        }
        assert!(
            longest <= d,
            "a point travels {longest} m, the bound says {d} m"
        );
        tightest = tightest.max(longest / d);
    }
    eprintln!(
        "the farthest-travelling point goes up to {:.0}% of the bound",
        tightest * 100.0
    );
}
