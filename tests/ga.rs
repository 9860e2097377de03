//! The GA core's operators.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trilimb::plan::ga::{self, Individual};

fn pop(f: &[f64]) -> Vec<Individual<u8>> {
    f.iter()
        .enumerate()
        .map(|(i, &f)| Individual {
            genes: vec![i as u8; 4],
            fitness: f,
        })
        .collect()
}

#[test]
fn roulette_selects_in_proportion_to_fitness() {
    let p = pop(&[1.0, 2.0, 3.0, 4.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = 200_000;
    let mut counts = [0usize; 4];
    for _ in 0..n {
        counts[ga::roulette(&p, &mut rng)] += 1;
    }
    for (i, c) in counts.iter().enumerate() {
        let expected = (i as f64 + 1.0) / 10.0;
        let got = *c as f64 / n as f64;
        assert!(
            (got - expected).abs() < 0.005,
            "individual {i}: {got:.4} vs {expected:.4}"
        );
    }
}

#[test]
fn expectation_selection_gives_floor_of_r_copies() {
    // f̄ = 2.5; R = 0.4, 0.8, 1.2, 1.6: every individual with R >= 1 gets at least one copy.
    let p = pop(&[1.0, 2.0, 3.0, 4.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let out = ga::reproduce_expectation(&p, 4, &mut rng);
    assert_eq!(out.len(), 4);
    assert!(out.iter().any(|i| i.genes[0] == 2) && out.iter().any(|i| i.genes[0] == 3));
}

#[test]
fn crossover_swaps_tails_and_preserves_genes() {
    let a = vec![1, 1, 1, 1, 1];
    let b = vec![2, 2, 2, 2, 2];
    let (x, y) = ga::crossover_at(&a, &b, 2);
    assert_eq!(x, vec![1, 1, 2, 2, 2]);
    assert_eq!(y, vec![2, 2, 1, 1, 1]);
    let mut p: Vec<Individual<u8>> = (0..50)
        .map(|i| Individual {
            genes: vec![(i % 2) as u8; 10],
            fitness: 1.0,
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let before: usize = p
        .iter()
        .map(|i| i.genes.iter().filter(|g| **g == 1).count())
        .sum();
    let crossed = ga::crossover_pool(&mut p, 0.8, &mut rng);
    let after: usize = p
        .iter()
        .map(|i| i.genes.iter().filter(|g| **g == 1).count())
        .sum();
    assert!(crossed > 10);
    assert_eq!(
        before, after,
        "crossover only moves genes between individuals"
    );
}

#[test]
fn mutation_rate_is_near_pm() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut genes = vec![0u8; 100_000];
    let n = ga::mutate(&mut genes, 0.05, &mut rng, |_| 1);
    assert!((n as f64 / 100_000.0 - 0.05).abs() < 0.003, "{n}");
    assert_eq!(genes.iter().filter(|g| **g == 1).count(), n);
}

#[test]
fn adaptive_probability_follows_eqs_8_and_9() {
    // p0 = 0.9, f_min = 0, f_max = 1, f̄ = 0.5, k = 2. For f = 1: rel = 1, Δ = 0.5:
    // p = 0.9 − 1 / (1 + e^(−1)) = 0.9 − 0.731059 = 0.168941.
    let p = ga::adaptive_probability(0.9, 1.0, 0.0, 1.0, 0.5, 2.0, 0.0);
    assert!(
        (p - (0.9 - 1.0 / (1.0 + (-1.0f64).exp()))).abs() < 1e-12,
        "{p}"
    );
    // For the weakest individual (rel = 0) the probability stays p0.
    assert_eq!(
        ga::adaptive_probability(0.9, 0.0, 0.0, 1.0, 0.5, 2.0, 0.0),
        0.9
    );
    // A flat population (f_max = f_min) keeps p0; the result is clamped at p_min.
    assert_eq!(
        ga::adaptive_probability(0.9, 0.3, 0.3, 0.3, 0.3, 2.0, 0.0),
        0.9
    );
    assert_eq!(
        ga::adaptive_probability(0.1, 1.0, 0.0, 1.0, 0.5, 2.0, 0.05),
        0.05
    );
}

#[test]
fn a_progressive_ga_phase_moves_the_cup_toward_the_target() {
    use nalgebra::Vector3;
    use std::path::Path;
    use trilimb::plan::progressive_ga::{plan_phase, GaParams, ReachTask};
    let sc = trilimb::scenario::Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"),
    )
    .unwrap();
    let m = trilimb::model::RobotModel::load(&sc.model_path).unwrap();
    let (base, q) = trilimb::kin::start_pose(&m, &sc.robot);
    let task = ReachTask {
        limb: 0,
        target: Vector3::new(0.17, 0.03, 0.12),
        tolerance: 0.005,
        balance_margin: 0.06,
        planes: vec![(Vector3::z(), Vector3::zeros())],
        support: None,
    };
    let d0 = (trilimb::kin::cup_face(
        &m,
        &trilimb::kin::forward(&m, &base, &q),
        m.limbs[0].cup_link,
    )
    .0 - task.target)
        .norm();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let plan = plan_phase(&m, &task, &GaParams::default(), &base, &q, 0, &mut rng);
    assert_eq!(plan.path.len(), 10);
    assert!(
        plan.distance < d0 - 0.02,
        "from {d0:.3} m to {:.3} m",
        plan.distance
    );
    assert_eq!(plan.generations.len(), 30);
    // The elitist model: the best fitness never falls from one generation to the next.
    for w in plan.generations.windows(2) {
        assert!(w[1].best >= w[0].best - 1e-12);
    }
    // Same seed, same plan.
    let mut rng2 = ChaCha8Rng::seed_from_u64(7);
    let again = plan_phase(&m, &task, &GaParams::default(), &base, &q, 0, &mut rng2);
    assert_eq!(plan.path, again.path);
}

mod vsga_rules {
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::path::Path;
    use trilimb::plan::progressive_ga::{plan_phase_with, GaParams, ReachTask, VsParams};

    fn setup() -> (
        trilimb::model::RobotModel,
        nalgebra::Isometry3<f64>,
        Vec<f64>,
    ) {
        let sc = trilimb::scenario::Scenario::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"),
        )
        .unwrap();
        let m = trilimb::model::RobotModel::load(&sc.model_path).unwrap();
        let (base, q) = trilimb::kin::start_pose(&m, &sc.robot);
        (m, base, q)
    }

    fn task(target: Vector3<f64>) -> ReachTask {
        ReachTask {
            limb: 0,
            target,
            tolerance: 0.005,
            balance_margin: 0.06,
            planes: vec![(Vector3::z(), Vector3::zeros())],
            support: None,
        }
    }

    /// One VSGA phase from the stand pose toward `t`.
    fn phase(
        t: &ReachTask,
        p: &GaParams,
        vs: &VsParams,
        obstacles: &[trilimb::kin::check::KnownObstacle],
        oscillating: bool,
        rng: &mut ChaCha8Rng,
    ) -> trilimb::plan::progressive_ga::PhasePlan {
        let (m, base, q) = setup();
        plan_phase_with(
            &m,
            t,
            p,
            Some(vs),
            obstacles,
            oscillating,
            &base,
            &q,
            0,
            rng,
        )
    }

    fn fired(plan: &trilimb::plan::progressive_ga::PhasePlan, rule: &str) -> usize {
        plan.generations
            .iter()
            .filter(|g| g.rules.iter().any(|r| r == rule))
            .count()
    }

    #[test]
    fn expectation_selection_and_adaptive_rates_fire_when_switched_on_and_not_otherwise() {
        let t = task(Vector3::new(0.17, 0.03, 0.12));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let on = phase(
            &t,
            &GaParams::default(),
            &VsParams::default(),
            &[],
            false,
            &mut rng,
        );
        assert_eq!(fired(&on, "expectation_selection"), 30);
        assert_eq!(fired(&on, "adaptive_pc_pm"), 30);
        assert!(
            on.generations.iter().any(|g| g.pc < 0.8),
            "eq. 8 lowers Pc for fit pairs"
        );
        let off = VsParams {
            expectation_selection: false,
            adaptive: false,
            ..VsParams::default()
        };
        let plan = phase(&t, &GaParams::default(), &off, &[], false, &mut rng);
        assert_eq!(
            fired(&plan, "expectation_selection") + fired(&plan, "adaptive_pc_pm"),
            0
        );
        assert!(plan.generations.iter().all(|g| g.pc == 0.8 && g.pm == 0.05));
    }

    #[test]
    fn the_elitist_model_is_abandoned_only_when_oscillating() {
        let t = task(Vector3::new(0.17, 0.03, 0.12));
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let osc = phase(
            &t,
            &GaParams::default(),
            &VsParams::default(),
            &[],
            true,
            &mut rng,
        );
        assert_eq!(fired(&osc, "abandon_elitism"), 30);
        let calm = phase(
            &t,
            &GaParams::default(),
            &VsParams::default(),
            &[],
            false,
            &mut rng,
        );
        assert_eq!(fired(&calm, "abandon_elitism"), 0);
    }

    #[test]
    fn the_population_is_replaced_when_almost_all_are_aborted() {
        let (m, base, q) = setup();
        // An obstacle around the cup where it stands: every path starts in collision, so
        // every individual is invalid.
        let cup = trilimb::kin::cup_face(
            &m,
            &trilimb::kin::forward(&m, &base, &q),
            m.limbs[0].cup_link,
        )
        .0;
        let ball = trilimb::kin::check::KnownObstacle {
            velocity: nalgebra::Vector3::zeros(),
            name: "ball".into(),
            shape: trilimb::kin::check::obstacle_shape(&trilimb::model::ShapeKind::Sphere {
                radius: 0.08,
            }),
            pose: nalgebra::Isometry3::translation(cup.x, cup.y, cup.z),
        };
        let t = task(Vector3::new(0.17, 0.03, 0.12));
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let plan = phase(
            &t,
            &GaParams::default(),
            &VsParams::default(),
            std::slice::from_ref(&ball),
            false,
            &mut rng,
        );
        assert_eq!(fired(&plan, "repopulate"), 30);
        assert!(plan.path.is_empty(), "no valid plan: the limb stays");
        let off = VsParams {
            repopulate: false,
            ..VsParams::default()
        };
        let plan = phase(
            &t,
            &GaParams::default(),
            &off,
            std::slice::from_ref(&ball),
            false,
            &mut rng,
        );
        assert_eq!(fired(&plan, "repopulate"), 0);
    }
}
