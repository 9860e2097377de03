//! Runs the first grade of Method B for a scenario's first move from its start pose and
//! prints the fittest objectives and whether each yields a valid path:
//! `cargo run --release --example first_grade -- worlds/climb_wall.toml`
//! (`PATHS=1` also prints the thigh, knee and cup along the chosen spline).
use nalgebra::Vector3;
use rand::SeedableRng;
use trilimb::kin;
use trilimb::kin::check::{Checker, Environment};
use trilimb::model::RobotModel;
use trilimb::plan::two_grade::{first_grade, MoveProblem};
use trilimb::scenario::Scenario;
use trilimb::sim::Sim;

fn main() {
    let path = std::env::args()
        .nth(1)
        .expect("usage: first_grade SCENARIO");
    let sc = Scenario::load(std::path::Path::new(&path)).expect("scenario");
    let model = RobotModel::load(&sc.model_path).expect("model");
    let (base, q) = trilimb::kin::start_pose(&model, &sc.robot);
    let sim = Sim::new(&model, &sc);
    let planes = sim.surfaces().iter().map(|s| (s.normal, s.point)).collect();
    let env = Environment::new(planes, vec![]);
    let checker = Checker::new(&model);
    let mv = &sc.task.climb.as_ref().expect("a climb scenario").moves[0];
    let limb = model.limb_id(&mv.limb).expect("limb");
    let target = Vector3::from(mv.target);
    let normal = if target.z.abs() < 1e-3 {
        Vector3::z()
    } else {
        -Vector3::x()
    };
    let mp = MoveProblem::standing(&model, &checker, &env, base, q, limb, target, normal);
    let mut p = trilimb::plan::config::PlannerConfig::of(&sc)
        .unwrap()
        .two_grade;
    // Optional overrides for trying budgets: FILL (0/1), FINAL, INNER, BALANCE, NEW_POPU, SEED; SEEDS=n
    // runs seeds 0..n and prints what the paper's Figs. 9-10 claim, over them.
    let var = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(v) = var("FINAL") {
        p.final_generations = v as usize;
    }
    if let Some(v) = var("INNER") {
        p.inner_generations = v as usize;
    }
    if let Some(v) = var("FILL") {
        p.fill_new_popu = v != 0.0;
    }
    if let Some(v) = var("NEW_POPU") {
        p.new_popu = v as usize;
    }
    if let Some(v) = var("BALANCE") {
        p.precision_balance = v;
    }
    if let Some(n) = var("SEEDS") {
        over_seeds(&mp, &p, n as u64);
        return;
    }
    let seed = var("SEED").map_or(sc.seed, |v| v as u64);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let t0 = std::time::Instant::now();
    let fg = first_grade(&mp, &p, &mut rng);
    println!(
        "{} generations in {:.1} ms, {} precise inner runs",
        fg.generations.len(),
        t0.elapsed().as_secs_f64() * 1e3,
        fg.precise_runs()
    );
    for (i, r) in fg.inner.iter().enumerate() {
        let o = &r.elite;
        println!(
            "inner run {i}: {} generations, precise {}; elite {:.1} mm, tilt {:.2} deg, collision {:.2} mm, balance {:.4} N m, valid {}",
            r.generations,
            r.precise,
            o.distance * 1e3,
            o.tilt.to_degrees(),
            o.collision * 1e3,
            o.balance,
            o.valid()
        );
    }
    for (_, o) in fg.ranked.iter().take(5) {
        let d = o.base.translation.vector - base.translation.vector;
        println!(
            "fitness {:.3} valid {} distance {:.1} mm tilt {:.1} deg collision {:.1} mm balance {:.2} body offset ({:.3}, {:.3}, {:.3}) {}",
            o.fitness,
            o.valid(),
            o.distance * 1e3,
            o.tilt.to_degrees(),
            o.collision * 1e3,
            o.balance,
            d.x,
            d.y,
            d.z,
            o.invalid.first().map(|r| r.to_string()).unwrap_or_default()
        );
        match mp.plan(&p, o) {
            Ok(pl) => {
                println!("  path ok, {:.1} s", pl.spline.duration());
                if std::env::var("PATHS").is_ok() {
                    let mut qq = pl.objective.q.clone();
                    let name = &model.limbs[limb].name;
                    let shank = model.link_id(&format!("{name}_shank")).expect("shank");
                    let thigh = model.link_id(&format!("{name}_thigh")).expect("thigh");
                    for i in 0..=10 {
                        let t = pl.spline.duration() * i as f64 / 10.0;
                        for (&j, v) in model.limbs[limb].worm.iter().zip(pl.spline.at(t)) {
                            qq[j] = v;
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
            Err(e) => println!("  path: {e}"),
        }
    }
}

/// The first grade over seeds 0..n: how often the elite is valid, meets the precision
/// requirement, and yields a checked path (the first of the ranked objectives that does, as
/// the planner takes it); how far the elite is from the target; how much of the final
/// fitness the first generation already had (the paper's Fig. 9 rises from there).
fn over_seeds(mp: &MoveProblem, p: &trilimb::plan::two_grade::TwoGradeParams, n: u64) {
    let (mut valid, mut precise, mut path) = (0, 0, 0);
    let (mut dist, mut tilt, mut first) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..n {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let fg = first_grade(mp, p, &mut rng);
        let o = &fg.ranked[0].1;
        valid += usize::from(o.valid());
        precise += usize::from(o.precise(p));
        path += usize::from(fg.ranked.iter().any(|(_, o)| mp.plan(p, o).is_ok()));
        dist.push(o.distance * 1e3);
        tilt.push(o.tilt.to_degrees());
        first.push(fg.generations[0].best / o.fitness.max(1e-9));
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[v.len() - 1])
    };
    let ((dm, dx), (tm, tx), (fm, _)) = (med(&mut dist), med(&mut tilt), med(&mut first));
    println!(
        "{n} seeds: elite valid {valid}, precise {precise}, a checked path {path}; distance median {dm:.1} mm (max {dx:.1}), tilt median {tm:.2} deg (max {tx:.2}); first generation's best / final: median {fm:.3}"
    );
}
