//! Kinematic feasibility of a two-move climb: runs the first grade of move 1 from the start
//! pose, puts cup 1 on its target with that objective, then runs the first grade of move 2
//! (limb b) from there, and prints both objectives' tilt, balance excess and yaw. Used to
//! lay out `worlds/climb_wall_two_cups.toml` (README, "Method B"):
//! `cargo run --release --example two_moves -- worlds/climb_wall_two_cups.toml`.
//! Environment overrides for a grid search: YAW0 (start yaw, deg), HIPB, HIPC (stance hip
//! yaw of legs b and c, deg), BX, BY (start body position, m), AY, TBY (the y of the two
//! wall targets, m).
use nalgebra::Vector3;
use rand::SeedableRng;
use trilimb::kin;
use trilimb::kin::check::{Checker, Environment};
use trilimb::model::RobotModel;
use trilimb::plan::two_grade::{first_grade, FirstGrade, MoveProblem, StanceCup, TwoGradeParams};
use trilimb::scenario::Scenario;
use trilimb::sim::Sim;

fn env_f(k: &str) -> Option<f64> {
    std::env::var(k).ok().and_then(|v| v.parse().ok())
}

/// The first grade with its retries, as the planner runs it: the last search and the rank
/// of the first objective that yields a valid path.
fn search(
    mp: &MoveProblem,
    p: &TwoGradeParams,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> (FirstGrade, Option<usize>) {
    let mut fg = first_grade(mp, p, rng);
    for _ in 1..p.attempts {
        if fg.ranked.iter().any(|(_, o)| mp.plan(p, o).is_ok()) {
            break;
        }
        fg = first_grade(mp, p, rng);
    }
    let ok = fg.ranked.iter().position(|(_, o)| mp.plan(p, o).is_ok());
    (fg, ok)
}

fn main() {
    let path = std::env::args().nth(1).expect("usage");
    let mut sc = Scenario::load(std::path::Path::new(&path)).expect("scenario");
    if let Some(v) = env_f("YAW0") {
        sc.robot.base_yaw_deg = v;
    }
    if let Some(v) = env_f("HIPB") {
        sc.robot.stance_hip_yaw_deg[1] = v;
    }
    if let Some(v) = env_f("HIPC") {
        sc.robot.stance_hip_yaw_deg[2] = v;
    }
    if let Some(v) = env_f("BX") {
        sc.robot.base_xy[0] = v;
    }
    if let Some(v) = env_f("BY") {
        sc.robot.base_xy[1] = v;
    }
    let climb = sc.task.climb.clone().expect("climb");
    let mut ta = Vector3::from(climb.moves[0].target);
    let mut tb = Vector3::from(climb.moves[1].target);
    if let Some(v) = env_f("AY") {
        ta.y = v;
    }
    if let Some(v) = env_f("TBY") {
        tb.y = v;
    }
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let sim = Sim::new(&model, &sc);
    let planes = sim.surfaces().iter().map(|s| (s.normal, s.point)).collect();
    let env = Environment::new(planes, vec![]);
    let checker = Checker::new(&model);
    let p = trilimb::plan::config::PlannerConfig::of(&sc)
        .unwrap()
        .two_grade;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(sc.seed);
    let nx = -Vector3::x();
    let mp = MoveProblem::standing(&model, &checker, &env, base, q, 0, ta, nx);
    let (fg, found) = search(&mp, &p, &mut rng);
    let Some(plan) = found.and_then(|i| mp.plan(&p, &fg.ranked[i].1).ok()) else {
        let o = &fg.ranked[0].1;
        println!(
            "move1 FAIL tilt {:.1} bal {:.2} dist {:.1} {:?}",
            o.tilt.to_degrees(),
            o.balance,
            o.distance * 1e3,
            o.invalid.first().map(|r| r.to_string())
        );
        return;
    };
    let o1 = &plan.objective;
    let (_, _, y1) = o1.base.rotation.euler_angles();
    let poses = kin::forward(&model, &o1.base, &o1.q);
    let up = Vector3::z();
    let cup = |l: usize, face: Vector3<f64>, n: Vector3<f64>| StanceCup {
        limb: l,
        ankle: kin::ankle_over_face(&model, &face, &n),
        face,
        normal: n,
        rotation: poses[model.limbs[l].cup_link].rotation,
    };
    let face_c = kin::cup_face(&model, &poses, model.limbs[2].cup_link).0;
    let face_b = kin::cup_face(&model, &poses, model.limbs[1].cup_link).0;
    let b = cup(1, face_b, up);
    let mp2 = MoveProblem {
        model: &model,
        checker: &checker,
        env: &env,
        base: o1.base,
        q: o1.q.clone(),
        limb: 1,
        target: tb,
        normal: nx,
        stance: vec![cup(0, ta, nx), cup(2, face_c, up)],
        start_ankle: b.ankle,
        start_normal: up,
        start_rotation: b.rotation,
        up,
    };
    let (fg2, ok) = search(&mp2, &p, &mut rng);
    let o = &fg2.ranked[ok.unwrap_or(0)].1;
    let (_, _, y2) = o.base.rotation.euler_angles();
    println!(
        "move1 ok tilt {:.1} yaw {:.1} | move2 {} tilt {:.1} bal {:.2} dist {:.1} yaw {:.1} {:?} {}",
        o1.tilt.to_degrees(),
        y1.to_degrees(),
        if ok.is_some() { "OK" } else { "FAIL" },
        o.tilt.to_degrees(),
        o.balance,
        o.distance * 1e3,
        y2.to_degrees(),
        o.invalid.first().map(|r| r.to_string()),
        ok.map_or_else(
            || mp2.plan(&p, o).err().unwrap_or_default(),
            |_| String::new()
        )
    );
}
