//! The work a search does, counted where it is done: forward kinematics, leg IK, validity
//! checks, geometry queries and fuzzy inferences. The planning clock
//! (`crate::run`'s modelled clock) turns a search's counts into simulated time with
//! [`WorkCosts`], so how long a method thinks is part of the run, the same on every machine
//! and for every seed.
//!
//! The counters are per thread: a run and its searches run on one thread (a sweep runs
//! several runs in parallel, each on its own), so a run reads only its own work.

use std::cell::Cell;

/// Counts of the primitive operations a search did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Work {
    /// Forward kinematics of the whole robot ([`crate::kin::forward`]).
    pub forward: u64,
    /// Leg inverse kinematics solves ([`crate::kin::leg_ik`]).
    pub ik: u64,
    /// Validity checks of a posed robot ([`crate::kin::check::Checker::check_poses`]).
    pub checks: u64,
    /// Steps of shape-to-shape distance queries ([`crate::kin::distance::distance`]: the
    /// checker's, the GA's obstacle term): one per query, and one more per GJK iteration
    /// of a pair without a closed form (a box or a cylinder), which costs tens of times a
    /// closed-form pair.
    pub distances: u64,
    /// Point-to-shape projections (a contact sphere's centre onto an obstacle: the
    /// compliance's loads and the sphere clearance of a path).
    pub projections: u64,
    /// Fuzzy inferences of the second grade.
    pub inferences: u64,
    /// Candidates a GA evaluated: a progressive-GA individual (its steps walked), a
    /// first-grade objective (its stance IK, balance and checks): the bookkeeping around
    /// the counted geometry.
    pub evaluations: u64,
}

impl Work {
    /// The work done since `earlier` (a snapshot taken before).
    pub fn since(self, earlier: Work) -> Work {
        Work {
            forward: self.forward - earlier.forward,
            ik: self.ik - earlier.ik,
            checks: self.checks - earlier.checks,
            distances: self.distances - earlier.distances,
            projections: self.projections - earlier.projections,
            inferences: self.inferences - earlier.inferences,
            evaluations: self.evaluations - earlier.evaluations,
        }
    }

    /// Whether nothing was counted.
    pub fn is_empty(&self) -> bool {
        *self == Work::default()
    }
}

/// What each counted operation costs the robot's computer (s), at `cpu_factor` 1, and what
/// a planner call that did any counted work costs besides (`per_call`: its own
/// bookkeeping, threat prediction, spline building).
///
/// Calibrated on this project's 2-core machine, 2026-12-22, in thread CPU time (so a
/// loaded machine measures the same): a non-negative least-squares fit, each call weighted
/// by 1/its time, of the 262 planner calls of 20 µs or more of 11 scenario × planner runs
/// at seed 1 (`examples/planning_clock.rs`) to their counted work, after the distance
/// routine became `kin::distance` (a GJK iteration counts as a distance step). On the same
/// runs at seed 2, which the fit did not see, modelled / measured per call: median 0.99,
/// p10 0.82, p90 1.14 (`docs/results/2026-12-22-planning-clock.md`). The fit puts a check's
/// and a GA evaluation's own cost at 0: what they cost is the kinematics and distances they
/// count.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct WorkCosts {
    pub per_call: f64,
    pub forward: f64,
    pub ik: f64,
    pub checks: f64,
    pub distances: f64,
    pub projections: f64,
    pub inferences: f64,
    pub evaluations: f64,
}

impl WorkCosts {
    /// The calibrated table.
    pub const CALIBRATED: WorkCosts = WorkCosts {
        per_call: 10.632e-6,
        forward: 0.762e-6,
        ik: 0.766e-6,
        checks: 0.0,
        distances: 0.583e-6,
        projections: 0.050e-6,
        inferences: 5.513e-6,
        evaluations: 0.0,
    };

    /// s of computing `w` takes (nothing when nothing was counted).
    pub fn seconds(&self, w: &Work) -> f64 {
        if w.is_empty() {
            return 0.0;
        }
        self.per_call
            + w.forward as f64 * self.forward
            + w.ik as f64 * self.ik
            + w.checks as f64 * self.checks
            + w.distances as f64 * self.distances
            + w.projections as f64 * self.projections
            + w.inferences as f64 * self.inferences
            + w.evaluations as f64 * self.evaluations
    }
}

thread_local! {
    static WORK: Cell<Work> = const { Cell::new(Work {
        forward: 0,
        ik: 0,
        checks: 0,
        distances: 0,
        projections: 0,
        inferences: 0,
        evaluations: 0,
    }) };
}

/// The counts so far on this thread.
pub fn snapshot() -> Work {
    WORK.with(Cell::get)
}

fn add(f: impl FnOnce(&mut Work)) {
    WORK.with(|c| {
        let mut w = c.get();
        f(&mut w);
        c.set(w);
    });
}

/// Counts one forward kinematics.
pub fn forward() {
    add(|w| w.forward += 1);
}

/// Counts one leg IK solve.
pub fn ik() {
    add(|w| w.ik += 1);
}

/// Counts one validity check.
pub fn check() {
    add(|w| w.checks += 1);
}

/// Counts `n` distance queries.
pub fn distances(n: u64) {
    add(|w| w.distances += n);
}

/// Counts `n` point projections.
pub fn projections(n: u64) {
    add(|w| w.projections += n);
}

/// Counts one GA candidate's evaluation.
pub fn evaluation() {
    add(|w| w.evaluations += 1);
}

/// Counts one fuzzy inference.
pub fn inference() {
    add(|w| w.inferences += 1);
}

/// s of CPU time this thread has used.
pub fn thread_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer; a failure leaves
    // it zeroed (then the measured clock charges nothing).
    unsafe {
        libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts);
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}
