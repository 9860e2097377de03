//! A small genetic-algorithm core of our own (the paper's method is the point): selection,
//! crossover, mutation and elitism as composable pieces over one seeded RNG. The
//! progressive GA, the variable-structure GA and Method B's first grade all use it.

use rand::Rng;

/// One individual: genes and its fitness (higher is better, never negative).
#[derive(Debug, Clone, PartialEq)]
pub struct Individual<G> {
    pub genes: Vec<G>,
    pub fitness: f64,
}

/// Fitness-proportionate (roulette-wheel) selection: the index of one individual, drawn
/// with probability `f_i / Σ f` (uniform when every fitness is zero).
pub fn roulette<G, R: Rng>(pop: &[Individual<G>], rng: &mut R) -> usize {
    let total: f64 = pop.iter().map(|i| i.fitness.max(0.0)).sum();
    if total <= 0.0 {
        return rng.random_range(0..pop.len());
    }
    let mut x = rng.random_range(0.0..total);
    for (i, ind) in pop.iter().enumerate() {
        x -= ind.fitness.max(0.0);
        if x < 0.0 {
            return i;
        }
    }
    pop.len() - 1
}

/// Reproduction by fitness proportion: `n` parents drawn by [`roulette`].
pub fn reproduce_proportional<G: Clone, R: Rng>(
    pop: &[Individual<G>],
    n: usize,
    rng: &mut R,
) -> Vec<Individual<G>> {
    (0..n).map(|_| pop[roulette(pop, rng)].clone()).collect()
}

/// Expectation selection (paper eqs. 6–7): the mean fitness f̄ = Σ f_i / n (eq. 6); each
/// individual's expectation R_i = f_i / f̄ (eq. 7); it gets ⌊R_i⌋ copies, and the
/// remaining places go by Bernoulli draws on the fractional parts (stochastic remainder).
pub fn reproduce_expectation<G: Clone, R: Rng>(
    pop: &[Individual<G>],
    n: usize,
    rng: &mut R,
) -> Vec<Individual<G>> {
    let mean = pop.iter().map(|i| i.fitness.max(0.0)).sum::<f64>() / pop.len() as f64;
    if mean <= 0.0 {
        return reproduce_proportional(pop, n, rng);
    }
    let mut out = Vec::with_capacity(n);
    let mut fractions = Vec::with_capacity(pop.len());
    for ind in pop {
        let r = ind.fitness.max(0.0) / mean;
        for _ in 0..(r.floor() as usize) {
            if out.len() < n {
                out.push(ind.clone());
            }
        }
        fractions.push(r.fract());
    }
    let mut guard = 0;
    while out.len() < n && guard < 100 * n {
        let i = rng.random_range(0..pop.len());
        if rng.random_bool(fractions[i].clamp(0.0, 1.0)) {
            out.push(pop[i].clone());
        }
        guard += 1;
    }
    while out.len() < n {
        out.push(pop[roulette(pop, rng)].clone());
    }
    out
}

/// Single-point crossover of two parents at `point` (genes before it from `a`).
pub fn crossover_at<G: Clone>(a: &[G], b: &[G], point: usize) -> (Vec<G>, Vec<G>) {
    let mut x = a[..point].to_vec();
    x.extend_from_slice(&b[point..]);
    let mut y = b[..point].to_vec();
    y.extend_from_slice(&a[point..]);
    (x, y)
}

/// The mating pool: each individual enters with probability `pc`; pool members are paired
/// at random and crossed at a random point. Returns how many pairs were crossed.
pub fn crossover_pool<G: Clone, R: Rng>(pop: &mut [Individual<G>], pc: f64, rng: &mut R) -> usize {
    let mut pool: Vec<usize> = (0..pop.len())
        .filter(|_| rng.random_bool(pc.clamp(0.0, 1.0)))
        .collect();
    // Random pairing: shuffle the pool.
    for i in (1..pool.len()).rev() {
        let j = rng.random_range(0..=i);
        pool.swap(i, j);
    }
    let mut crossed = 0;
    for pair in pool.chunks_exact(2) {
        let len = pop[pair[0]].genes.len();
        if len < 2 {
            continue;
        }
        let point = rng.random_range(1..len);
        let (x, y) = crossover_at(&pop[pair[0]].genes, &pop[pair[1]].genes, point);
        pop[pair[0]].genes = x;
        pop[pair[1]].genes = y;
        crossed += 1;
    }
    crossed
}

/// Mutation: each gene is replaced by a random allele with probability `pm`. Returns the
/// number of genes mutated.
pub fn mutate<G, R: Rng>(
    genes: &mut [G],
    pm: f64,
    rng: &mut R,
    mut allele: impl FnMut(&mut R) -> G,
) -> usize {
    let mut n = 0;
    for g in genes.iter_mut() {
        if rng.random_bool(pm.clamp(0.0, 1.0)) {
            *g = allele(rng);
            n += 1;
        }
    }
    n
}

/// The index of the fittest individual.
pub fn best<G>(pop: &[Individual<G>]) -> usize {
    let mut b = 0;
    for (i, ind) in pop.iter().enumerate() {
        if ind.fitness > pop[b].fitness {
            b = i;
        }
    }
    b
}

/// Fitness statistics of a population: (best, mean, worst).
pub fn stats<G>(pop: &[Individual<G>]) -> (f64, f64, f64) {
    let best = pop.iter().map(|i| i.fitness).fold(f64::MIN, f64::max);
    let worst = pop.iter().map(|i| i.fitness).fold(f64::MAX, f64::min);
    let mean = pop.iter().map(|i| i.fitness).sum::<f64>() / pop.len().max(1) as f64;
    (best, mean, worst)
}

/// The constants of eqs. 8–9 for one rate: P0, the gain k (k_c or k_cm) and the bounds the
/// rate is kept in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adaptive {
    /// P_c0 or P_m0: the rate of an individual at the population's mean fitness.
    pub p0: f64,
    /// k_c (eq. 8) or k_cm (eq. 9).
    pub k: f64,
    /// The rate never leaves [p_min, p_max].
    pub p_min: f64,
    pub p_max: f64,
}

/// Adaptive crossover and mutation probability (paper eqs. 8–9), as we read them:
///
/// `p = P0 · (1 − r · s(k·Δ))`, clamped to `[p_min, p_max]`, where
/// - `r = (f − f_min) / (f_max − f_min)` is the paper's first factor, `f` the larger fitness
///   of the two crossover parents (eq. 8) or the fitness of the individual to mutate (eq. 9);
/// - `Δ = (f − f̄) / (f_max − f_min)` (the paper leaves Δ_i undefined): how far the
///   individual is above (Δ > 0) or below (Δ < 0) the population's mean;
/// - `s(x) = 2 / (1 + e^(−x)) − 1` is the paper's logistic `1 / (1 + e^(−x))` centred on
///   zero (×2 − 1).
///
/// Why the two changes: as printed, the logistic lies in (0, 1) and the term is subtracted
/// from P0 unscaled, so the rate can only fall (the measured means were 0.39 for Pc and
/// 0.009 for Pm, against 0.8 and 0.05), and eq. 9 takes up to 1 from P_m0 = 0.05. Centred
/// and taken relative to P0, a fitter-than-average individual gets a lower rate (it is
/// kept) and a weaker-than-average one a higher rate (it is explored), which is what the
/// adaptive rates are for; the population's mean individual keeps P0, and the weakest
/// (r = 0) keeps P0 as in the printed form. A flat population (f_max = f_min) keeps P0.
pub fn adaptive_probability(a: &Adaptive, f: f64, f_min: f64, f_max: f64, f_mean: f64) -> f64 {
    let span = f_max - f_min;
    if span <= 0.0 {
        return a.p0.clamp(a.p_min, a.p_max);
    }
    let rel = (f - f_min) / span;
    let delta = (f - f_mean) / span;
    let s = 2.0 / (1.0 + (-a.k * delta).exp()) - 1.0;
    (a.p0 * (1.0 - rel * s)).clamp(a.p_min, a.p_max)
}
