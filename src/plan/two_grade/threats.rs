//! What threatens a swing: the known obstacles not yet handled (or moved since), and
//! whether they changed since the path ahead was last checked.

use super::params::TwoGradeParams;
use super::TwoGrade;
use crate::kin::check::KnownObstacle;
use crate::plan::Problem;
use nalgebra::Vector3;

/// The obstacles a swing must answer: those not yet handled, or handled but moved since
/// (`recheck_distance`); where they are now, and every place the checker's prediction
/// counts them at.
pub(super) struct Threats {
    pub now: Vec<KnownObstacle>,
    pub places: Vec<KnownObstacle>,
    /// Every one of them was handled before (and has moved since): the path ahead is
    /// threatened only if it comes within the hand-back's own clearance, so that a moving
    /// obstacle does not toggle the second grade on and off.
    pub handled_before: bool,
}

impl Threats {
    pub(super) fn of(tg: &TwoGrade, problem: &Problem) -> Threats {
        let active = |o: &KnownObstacle| {
            tg.handled.iter().all(|(n, at)| {
                *n != o.name
                    || (o.pose.translation.vector - at).norm() >= tg.params.recheck_distance
            })
        };
        let now: Vec<KnownObstacle> = problem
            .environment
            .obstacles()
            .iter()
            .filter(|o| active(o))
            .cloned()
            .collect();
        let names: Vec<&str> = now.iter().map(|o| o.name.as_str()).collect();
        let places = problem
            .environment
            .places()
            .into_iter()
            .filter(|o| names.contains(&o.name.as_str()))
            .collect();
        let handled_before = now
            .iter()
            .all(|o| tg.handled.iter().any(|(n, _)| *n == o.name));
        Threats {
            now,
            places,
            handled_before,
        }
    }

    /// m the path ahead must keep from these obstacles before an answer is needed.
    pub fn threshold(&self, p: &TwoGradeParams) -> f64 {
        if self.handled_before {
            p.resume_path_clearance
        } else {
            p.threat_clearance
        }
    }

    pub fn names(&self) -> Vec<String> {
        self.now.iter().map(|o| o.name.clone()).collect()
    }
}

/// Each obstacle's name and position.
pub(super) fn positions(obstacles: &[KnownObstacle]) -> Vec<(String, Vector3<f64>)> {
    obstacles
        .iter()
        .map(|o| (o.name.clone(), o.pose.translation.vector))
        .collect()
}

impl TwoGrade {
    /// Whether the threatening obstacles appeared, vanished or moved `recheck_distance`
    /// since the path ahead was last checked against them.
    pub(super) fn changed_since_check(&self, now: &[KnownObstacle]) -> bool {
        now.len() != self.grade2.checked.len()
            || now.iter().zip(&self.grade2.checked).any(|(o, (n, at))| {
                o.name != *n
                    || (o.pose.translation.vector - at).norm() >= self.params.recheck_distance
            })
    }
}
