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

fn rate(p0: f64, k: f64, p_min: f64, p_max: f64) -> ga::Adaptive {
    ga::Adaptive {
        p0,
        k,
        p_min,
        p_max,
    }
}

#[test]
fn adaptive_probability_follows_eqs_8_and_9_as_documented() {
    // p = P0 (1 − r s(kΔ)), s(x) = 2/(1 + e^−x) − 1, r = (f − f_min)/(f_max − f_min),
    // Δ = (f − f̄)/(f_max − f_min). P0 = 0.8, k = 2, f_min = 0, f_max = 1, f̄ = 0.5.
    let a = rate(0.8, 2.0, 0.0, 1.0);
    let s = |x: f64| 2.0 / (1.0 + (-x).exp()) - 1.0;
    // The fittest: r = 1, Δ = 0.5 → 0.8 (1 − s(1)).
    let p = ga::adaptive_probability(&a, 1.0, 0.0, 1.0, 0.5);
    assert!((p - 0.8 * (1.0 - s(1.0))).abs() < 1e-12, "{p}");
    // Below the mean: r = 0.25, Δ = −0.25 → 0.8 (1 + 0.25 s(0.5)) > P0.
    let p = ga::adaptive_probability(&a, 0.25, 0.0, 1.0, 0.5);
    assert!((p - 0.8 * (1.0 + 0.25 * s(0.5))).abs() < 1e-12, "{p}");
    // The mean individual and the weakest keep P0; a flat population keeps P0.
    assert_eq!(ga::adaptive_probability(&a, 0.5, 0.0, 1.0, 0.5), 0.8);
    assert_eq!(ga::adaptive_probability(&a, 0.0, 0.0, 1.0, 0.5), 0.8);
    assert_eq!(ga::adaptive_probability(&a, 0.3, 0.3, 0.3, 0.3), 0.8);
    // The bounds: P_min and P_max hold.
    let tight = rate(0.8, 20.0, 0.7, 0.85);
    assert_eq!(ga::adaptive_probability(&tight, 1.0, 0.0, 1.0, 0.5), 0.7);
    assert_eq!(ga::adaptive_probability(&tight, 0.4, 0.0, 1.0, 0.9), 0.85);
}

#[test]
fn adaptive_rates_move_both_ways_over_a_population() {
    // A spread population: the rates of eq. 9 for every individual lie on both sides of P0,
    // fitter individuals lower; the defaults of VsParams are the constants used.
    let v = trilimb::plan::progressive_ga::VsParams::default();
    assert_eq!((v.k_c, v.k_cm), (5.0, 5.0));
    assert_eq!(
        (v.pc_min, v.pc_max, v.pm_min, v.pm_max),
        (0.3, 1.0, 0.005, 0.1)
    );
    let a = rate(0.05, v.k_cm, v.pm_min, v.pm_max);
    let f: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
    let mean = f.iter().sum::<f64>() / f.len() as f64;
    let p: Vec<f64> = f
        .iter()
        .map(|&x| ga::adaptive_probability(&a, x, 0.0, 1.0, mean))
        .collect();
    assert!(p.iter().any(|&x| x > 0.05 + 1e-6), "{p:?}");
    assert!(p.iter().any(|&x| x < 0.05 - 1e-6), "{p:?}");
    assert!(p[10] < p[5] && p[5] <= p[3], "{p:?}");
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
    use trilimb::kin::check::KnownObstacle;
    use trilimb::plan::progressive_ga::{
        plan_phase_ctx, GaParams, PhaseContext, PhasePlan, ReachTask, VsParams, VsRule,
    };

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

    fn target() -> ReachTask {
        task(Vector3::new(0.17, 0.03, 0.12))
    }

    /// Every rule off: what is left of the VSGA is the plain GA's engine.
    fn no_rules() -> VsParams {
        VsParams {
            abandon_elitism: false,
            expectation_selection: false,
            repopulate: false,
            adaptive: false,
            ..VsParams::default()
        }
    }

    /// One phase from the stand pose toward `t` (`vs` None: the plain GA).
    fn phase(
        t: &ReachTask,
        vs: Option<&VsParams>,
        ctx: &PhaseContext,
        rng: &mut ChaCha8Rng,
    ) -> PhasePlan {
        let (m, base, q) = setup();
        plan_phase_ctx(
            &m,
            t,
            &GaParams::default(),
            vs,
            &VsParams::default(),
            ctx,
            &base,
            &q,
            0,
            rng,
        )
    }

    fn fired(plan: &PhasePlan, rule: VsRule) -> usize {
        let by_stats = plan
            .generations
            .iter()
            .filter(|g| g.rules.iter().any(|r| r == rule.name()))
            .count();
        assert_eq!(by_stats, plan.rules[rule.index()], "{rule:?}");
        by_stats
    }

    /// Where cup a's face is in the stand pose (world, m).
    fn start_cup() -> Vector3<f64> {
        let (m, base, q) = setup();
        trilimb::kin::cup_face(
            &m,
            &trilimb::kin::forward(&m, &base, &q),
            m.limbs[0].cup_link,
        )
        .0
    }

    /// A ball of radius `r` around the cup where it stands.
    fn ball_at_cup(r: f64) -> KnownObstacle {
        let cup = start_cup();
        KnownObstacle {
            velocity: Vector3::zeros(),
            name: "ball".into(),
            shape: trilimb::kin::check::obstacle_shape(&trilimb::model::ShapeKind::Sphere {
                radius: r,
            }),
            pose: nalgebra::Isometry3::translation(cup.x, cup.y, cup.z),
        }
    }

    /// A phase's evaluation budget at the default GaParams: 50 x (30 + 1).
    const BUDGET: usize = 50 * 31;

    #[test]
    fn every_variant_spends_the_same_evaluation_budget_per_phase() {
        // The fair ablation (issue #18): the plain GA, the VSGA and each VSGA with one rule
        // off evaluate exactly population x (generations + 1) individuals in a phase, with
        // the ball around the cup (almost all aborted: rule 3 re-populates) and without it.
        let ball = ball_at_cup(0.03);
        let mut variants: Vec<Option<VsParams>> = vec![None, Some(VsParams::default())];
        for r in VsRule::ALL {
            let mut v = VsParams::default();
            match r {
                VsRule::AbandonElitism => v.abandon_elitism = false,
                VsRule::ExpectationSelection => v.expectation_selection = false,
                VsRule::Repopulate => v.repopulate = false,
                VsRule::AdaptiveRates => v.adaptive = false,
            }
            variants.push(Some(v));
        }
        let mut repopulated = 0;
        for obstacles in [vec![], vec![ball]] {
            let ctx = PhaseContext {
                obstacles: &obstacles,
                sign_oscillating: true,
                ..PhaseContext::default()
            };
            for v in &variants {
                let plan = phase(
                    &target(),
                    v.as_ref(),
                    &ctx,
                    &mut ChaCha8Rng::seed_from_u64(6),
                );
                assert_eq!(plan.evaluations, BUDGET, "{v:?}");
                repopulated += plan.rules[VsRule::Repopulate.index()];
            }
        }
        // The budget was tested where it binds: re-populations happened.
        assert!(repopulated > 0);
    }

    #[test]
    fn the_plain_ga_and_the_vsga_without_rules_and_eq5_are_the_same_search() {
        // The two GAs share the evaluation and the engine: the VSGA with its rules off and
        // eq. 4 makes exactly the plain GA's plan, draw for draw, obstacles or not.
        let ball = ball_at_cup(0.03);
        for obstacles in [vec![], vec![ball]] {
            let ctx = PhaseContext {
                obstacles: &obstacles,
                ..PhaseContext::default()
            };
            let plain = phase(&target(), None, &ctx, &mut ChaCha8Rng::seed_from_u64(5));
            let eq4 = VsParams {
                fitness_eq5: false,
                ..no_rules()
            };
            let same = phase(
                &target(),
                Some(&eq4),
                &ctx,
                &mut ChaCha8Rng::seed_from_u64(5),
            );
            assert_eq!(plain.path, same.path);
            assert_eq!(plain.generations, same.generations);
        }
    }

    #[test]
    fn the_plain_ga_aborts_individuals_that_touch_an_obstacle() {
        // Regression (issue #18): the plain GA checked obstacles only when the VSGA's rules
        // were on, so its plans drove into the ball. A ball on the cup's way to a point
        // beside it: the plain GA's path keeps clear of it at every step.
        let (m, base, q) = setup();
        let t = task(Vector3::new(0.17, 0.09, 0.04));
        let ball = KnownObstacle {
            velocity: Vector3::zeros(),
            name: "ball".into(),
            shape: parry3d::shape::SharedShape::ball(0.012),
            pose: nalgebra::Isometry3::translation(0.183, 0.041, 0.03),
        };
        let env = trilimb::kin::check::Environment::new(vec![], vec![ball.clone()]);
        let checker = trilimb::kin::check::Checker::new(&m);
        assert!(checker
            .check(&base, &q, &env)
            .obstacle_collisions
            .is_empty());
        let obstacles = [ball];
        let ctx = PhaseContext {
            obstacles: &obstacles,
            ..PhaseContext::default()
        };
        let mut touched = 0;
        for seed in 0..5 {
            let plan = phase(&t, None, &ctx, &mut ChaCha8Rng::seed_from_u64(seed));
            assert!(
                !plan.path.is_empty(),
                "seed {seed}: no valid plan: {:?}",
                plan.generations
                    .iter()
                    .map(|g| g.aborted)
                    .collect::<Vec<_>>()
            );
            for c in &plan.path {
                let mut qq = q.clone();
                for (k, &j) in m.limbs[0].worm.iter().enumerate() {
                    qq[j] = c[k];
                }
                for &j in &m.limbs[0].ankle {
                    qq[j] = 0.0;
                }
                touched += !checker
                    .check(&base, &qq, &env)
                    .obstacle_collisions
                    .is_empty() as usize;
            }
            // The ball is in the way: more individuals abort with it than without.
            let free = phase(
                &t,
                None,
                &PhaseContext::default(),
                &mut ChaCha8Rng::seed_from_u64(seed),
            );
            let aborted = |p: &PhasePlan| p.generations.iter().map(|g| g.aborted).sum::<usize>();
            assert!(aborted(&plan) > aborted(&free), "seed {seed}");
        }
        assert_eq!(touched, 0);
    }

    #[test]
    fn expectation_selection_and_adaptive_rates_act_when_switched_on_and_not_otherwise() {
        let t = target();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let on = VsParams {
            abandon_elitism: false,
            repopulate: false,
            ..VsParams::default()
        };
        let plan = phase(&t, Some(&on), &PhaseContext::default(), &mut rng);
        assert_eq!(fired(&plan, VsRule::ExpectationSelection), 30);
        assert_eq!(fired(&plan, VsRule::AdaptiveRates), 30);
        assert!(
            plan.generations.iter().any(|g| g.pc != 0.8 && g.pm != 0.05),
            "eqs. 8-9 move the rates"
        );
        let plan = phase(&t, Some(&no_rules()), &PhaseContext::default(), &mut rng);
        for r in VsRule::ALL {
            assert_eq!(fired(&plan, r), 0, "{r:?}");
        }
        assert!(plan.generations.iter().all(|g| g.pc == 0.8 && g.pm == 0.05));
    }

    #[test]
    fn the_elitist_model_is_abandoned_only_in_oscillating_generations_and_only_when_on() {
        let t = target();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let abandon = VsParams {
            abandon_elitism: true,
            ..no_rules()
        };
        let sign = PhaseContext {
            sign_oscillating: true,
            ..PhaseContext::default()
        };
        let plan = phase(&t, Some(&abandon), &sign, &mut rng);
        assert_eq!(fired(&plan, VsRule::AbandonElitism), 30);
        let calm = phase(&t, Some(&abandon), &PhaseContext::default(), &mut rng);
        assert_eq!(fired(&calm, VsRule::AbandonElitism), 0);
        // The elitist model kept: the best fitness never falls.
        for w in calm.generations.windows(2) {
            assert!(w[1].best >= w[0].best - 1e-12);
        }
        // Rule off: oscillating or not, the elitist model stays and nothing is recorded.
        let plan = phase(&t, Some(&no_rules()), &sign, &mut rng);
        assert_eq!(fired(&plan, VsRule::AbandonElitism), 0);
        for w in plan.generations.windows(2) {
            assert!(w[1].best >= w[0].best - 1e-12);
        }
    }

    #[test]
    fn the_revisit_test_fires_per_generation_when_the_elite_goes_back() {
        // The target where the cup stands: the elite's path ends where the limb started. With
        // that start listed as an earlier phase's, test (b) fires in the generations whose
        // elite ends within revisit_deg of it, and rule 1 acts in exactly those.
        let (m, _, q) = setup();
        let t = task(start_cup());
        let q0 = m.limbs[0].worm.map(|j| q[j]);
        let visited = [q0];
        let ctx = PhaseContext {
            visited: &visited,
            ..PhaseContext::default()
        };
        let abandon = VsParams {
            abandon_elitism: true,
            ..no_rules()
        };
        let plan = phase(&t, Some(&abandon), &ctx, &mut ChaCha8Rng::seed_from_u64(3));
        assert!(plan.revisits > 0, "the elite never went back");
        assert_eq!(fired(&plan, VsRule::AbandonElitism), plan.revisits);
        // Without earlier configurations the test has nothing to go back to.
        let plan = phase(
            &t,
            Some(&abandon),
            &PhaseContext::default(),
            &mut ChaCha8Rng::seed_from_u64(3),
        );
        assert_eq!(plan.revisits, 0);
        // The test switched off.
        let off = VsParams {
            oscillation_revisit: false,
            ..abandon
        };
        let plan = phase(&t, Some(&off), &ctx, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(plan.revisits, 0);
    }

    #[test]
    fn the_phase_distance_test_counts_sign_changes_in_its_window() {
        use trilimb::plan::progressive_ga::sign_changes;
        // Nearer, farther, nearer: two changes of sign.
        assert_eq!(sign_changes(&[0.100, 0.090, 0.095, 0.088], 4, 0.001), 2);
        // Steadily nearer: none; changes below the threshold do not count.
        assert_eq!(sign_changes(&[0.100, 0.090, 0.080, 0.070], 4, 0.001), 0);
        assert_eq!(sign_changes(&[0.100, 0.0995, 0.1, 0.0996], 4, 0.001), 0);
        // Only the last `window` changes count.
        assert_eq!(
            sign_changes(&[0.1, 0.09, 0.1, 0.09, 0.08, 0.07], 2, 0.001),
            0
        );
    }

    #[test]
    fn the_population_is_replaced_when_almost_all_are_aborted_and_the_elite_is_counted_invalid() {
        // Regression (issue #18): the elitist model marked the elite valid even when it was
        // aborted. A ball around the cup aborts every individual; with abort_fraction 1 the
        // population must count as wholly aborted (it never did: the elite counted valid),
        // so rule 3 acts in every generation.
        let ball = ball_at_cup(0.08);
        let obstacles = [ball];
        let ctx = PhaseContext {
            obstacles: &obstacles,
            ..PhaseContext::default()
        };
        let all = VsParams {
            repopulate: true,
            abort_fraction: 1.0,
            ..no_rules()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let plan = phase(&target(), Some(&all), &ctx, &mut rng);
        // Each re-population costs 50 evaluations of the phase's 50 x 31: it acts in every
        // generation but the last two (which leave no generation to evolve a new one).
        assert_eq!(plan.evaluations, BUDGET);
        assert!(plan.generations.len() < 30);
        assert_eq!(fired(&plan, VsRule::Repopulate), plan.generations.len() - 2);
        assert!(plan.generations.iter().all(|g| g.aborted == 50));
        assert!(plan.path.is_empty(), "no valid plan: the limb stays");
        let off = VsParams {
            repopulate: false,
            ..all
        };
        let plan = phase(&target(), Some(&off), &ctx, &mut rng);
        assert_eq!(fired(&plan, VsRule::Repopulate), 0);
    }

    #[test]
    fn re_population_is_random_unless_the_elite_is_kept() {
        // abort_fraction 0: rule 3 acts in every generation. A random population each time:
        // the best fitness falls somewhere; keeping the elite, it never falls.
        let t = target();
        let random = VsParams {
            repopulate: true,
            abort_fraction: 0.0,
            ..no_rules()
        };
        let plan = phase(
            &t,
            Some(&random),
            &PhaseContext::default(),
            &mut ChaCha8Rng::seed_from_u64(4),
        );
        assert_eq!(fired(&plan, VsRule::Repopulate), plan.generations.len() - 2);
        assert!(plan
            .generations
            .windows(2)
            .any(|w| w[1].best < w[0].best - 1e-9));
        let keep = VsParams {
            repopulate_keep_elite: true,
            ..random
        };
        let plan = phase(
            &t,
            Some(&keep),
            &PhaseContext::default(),
            &mut ChaCha8Rng::seed_from_u64(4),
        );
        for w in plan.generations.windows(2) {
            assert!(w[1].best >= w[0].best - 1e-12);
        }
    }
}
