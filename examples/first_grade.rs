//! Runs the first grade of Method B for a scenario's first move from its start state and
//! prints the best objectives: `cargo run --release --example first_grade -- worlds/climb_wall.toml`.
use nalgebra::Vector3;
use rand::SeedableRng;
use trilimb::kin;
use trilimb::kin::check::{Checker, Environment};
use trilimb::model::RobotModel;
use trilimb::plan::two_grade::{first_grade, MoveProblem, StanceCup};
use trilimb::scenario::Scenario;
use trilimb::sim::Sim;

fn main() {
    let path = std::env::args().nth(1).expect("scenario path");
    let sc = Scenario::load(std::path::Path::new(&path)).expect("scenario");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = Sim::start_pose(&model, &sc);
    let sim = Sim::new(&model, &sc);
    let planes = sim.surfaces.iter().map(|s| (s.normal, s.point)).collect();
    let env = Environment::new(planes, vec![]);
    let checker = Checker::new(&model);
    let mv = &sc.task.climb.as_ref().expect("climb").moves[0];
    let limb = model.limb_id(&mv.limb).expect("limb");
    let poses = kin::forward(&model, &base, &q);
    let up = Vector3::z();
    let stance = (0..3)
        .filter(|&l| l != limb)
        .map(|l| {
            let (face, _) = kin::cup_face(&model, &poses, model.limbs[l].cup_link);
            StanceCup {
                limb: l,
                ankle: kin::ankle_over_face(&model, &face, &up),
                face,
                normal: up,
                rotation: poses[model.limbs[l].cup_link].rotation,
            }
        })
        .collect();
    for l in 0..3 {
        println!(
            "cup {} at {:?}",
            l,
            kin::cup_face(&model, &poses, model.limbs[l].cup_link)
                .0
                .as_slice()
        );
    }
    let (face, _) = kin::cup_face(&model, &poses, model.limbs[limb].cup_link);
    let target = Vector3::from(mv.target);
    let normal = if target.z.abs() < 1e-3 {
        up
    } else {
        -Vector3::x()
    };
    let mp = MoveProblem {
        model: &model,
        checker: &checker,
        env: &env,
        base,
        q: q.clone(),
        limb,
        target,
        normal,
        stance,
        start_ankle: kin::ankle_over_face(&model, &face, &up),
        start_normal: up,
        start_rotation: poses[model.limbs[limb].cup_link].rotation,
        up,
    };
    let p = sc.task.two_grade.unwrap_or_default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(sc.seed);
    let t0 = std::time::Instant::now();
    let fg = first_grade(&mp, &p, &mut rng);
    println!(
        "{} generations in {:.1} ms, {} precise inner runs",
        fg.generations.len(),
        t0.elapsed().as_secs_f64() * 1e3,
        fg.precise_runs
    );
    for (_, o) in fg.ranked.iter().take(5) {
        let d = o.base.translation.vector - base.translation.vector;
        println!(
            "fit {:.3} valid {} dist {:.1} mm tilt {:.1} deg coll {:.1} mm bal {:.2} body d=({:.3},{:.3},{:.3}) {}",
            o.fitness, o.valid, o.distance * 1e3, o.tilt.to_degrees(), o.collision * 1e3, o.balance, d.x, d.y, d.z,
            o.reason.clone().unwrap_or_default()
        );
        match mp.plan(&p, o) {
            Ok(pl) => {
                println!("  plan ok, {:.1} s", pl.spline.duration());
                if std::env::var("PATHS").is_ok() {
                    let mut qq = pl.objective.q.clone();
                    let shank = model.link_id("a_shank").expect("shank");
                    let thigh = model.link_id("a_thigh").expect("thigh");
                    for i in 0..=10 {
                        let t = pl.spline.duration() * i as f64 / 10.0;
                        let v = pl.spline.at(t);
                        for k in 0..3 {
                            qq[model.limbs[limb].worm[k]] = v[k];
                        }
                        let ps = kin::forward(&model, &pl.objective.base, &qq);
                        let f = |l: usize| ps[l].translation.vector;
                        println!(
                            "   t {t:5.2} thigh {:.3?} knee {:.3?} cup {:.3?}",
                            f(thigh).as_slice(),
                            f(shank).as_slice(),
                            f(model.limbs[limb].cup_link).as_slice()
                        );
                    }
                }
            }
            Err(e) => println!("  plan: {e}"),
        }
    }
}
