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

/// Adaptive crossover and mutation probability (paper eqs. 8–9):
/// `p = p0 − (f − f_min) / (f_max − f_min) · 1 / (1 + e^(−k·Δ))`, with `f` the larger fitness
/// of the two crossover parents (eq. 8) or the fitness of the individual to mutate (eq. 9).
/// The paper leaves Δ undefined; we take Δ = (f − f̄) / (f_max − f_min), how far above the
/// mean the individual is (documented in the README), and clamp p to [p_min, p0].
pub fn adaptive_probability(
    p0: f64,
    f: f64,
    f_min: f64,
    f_max: f64,
    f_mean: f64,
    k: f64,
    p_min: f64,
) -> f64 {
    let span = f_max - f_min;
    if span <= 0.0 {
        return p0;
    }
    let rel = (f - f_min) / span;
    let delta = (f - f_mean) / span;
    (p0 - rel / (1.0 + (-k * delta).exp())).clamp(p_min, p0)
}
