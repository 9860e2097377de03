//! An evaluated objective configuration of Method B's first grade (eq. 12's terms) and
//! why one can be invalid.

use super::params::TwoGradeParams;
use crate::kin::check::Report as CheckReport;
use crate::kin::IkFailure;
use nalgebra::Isometry3;

/// An evaluated objective configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub base: Isometry3<f64>,
    /// Every joint (model order): stance legs from stance IK, the moving limb's from the
    /// genes, ankles 0.
    pub q: Vec<f64>,
    /// f2 (m), f3 (m, without tilt), tilt (rad), f4 (N·m).
    pub collision: f64,
    pub distance: f64,
    pub tilt: f64,
    pub balance: f64,
    pub fitness: f64,
    /// What made it invalid (empty when valid).
    pub invalid: Vec<Invalid>,
    /// The checker found the body or a limb touching or inside a known obstacle: Step 2
    /// eliminates the individual (fitness 0).
    pub touches_obstacle: bool,
}

/// Why an objective configuration is invalid (f1 = 1 of eq. 12).
#[derive(Debug, Clone, PartialEq)]
pub enum Invalid {
    /// A stance leg cannot hold the body pose (stance IK), `before_release`: with the
    /// moving cup still holding at the end of the weight shift.
    Stance {
        limb: String,
        failure: IkFailure,
        before_release: bool,
    },
    /// The checker's report: joint limits, self-collision, a surface or an obstacle.
    Check(Box<CheckReport>),
    /// An ankle bends `deg` (past `ankle_max_deg`), at the objective or before the cup
    /// lets go.
    AnkleBend { deg: f64, before_release: bool },
    /// The knee is `deg` from straight with the cup on the target (at least `min_deg`).
    KneeStraight { deg: f64, min_deg: f64 },
    /// The cup just lifted off is out of the limb's reach from this body pose.
    LiftedOutOfReach(IkFailure),
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Invalid::Stance {
                limb,
                failure,
                before_release,
            } => write!(
                f,
                "{}stance leg {limb} cannot hold: {failure}",
                if *before_release {
                    "before the cup lets go: "
                } else {
                    ""
                }
            ),
            Invalid::Check(r) => {
                let mut parts = Vec::new();
                if !r.joint_limits.is_empty() {
                    parts.push(format!("{} joint(s) past a limit", r.joint_limits.len()));
                }
                if !r.self_collisions.is_empty() {
                    parts.push("limbs collide".to_string());
                }
                if !r.surface_collisions.is_empty() {
                    parts.push("a link inside a surface".to_string());
                }
                if !r.obstacle_collisions.is_empty() {
                    parts.push("a link touches an obstacle".to_string());
                }
                write!(f, "{}", parts.join(", "))
            }
            Invalid::AnkleBend {
                deg,
                before_release,
            } => write!(
                f,
                "{} ankle bends {deg:.1} deg{}",
                if *before_release { "an" } else { "a stance" },
                if *before_release {
                    " before the cup lets go"
                } else {
                    ""
                }
            ),
            Invalid::KneeStraight { deg, min_deg } => write!(
                f,
                "the knee is {deg:.1} deg from straight with the cup on the target (at least {min_deg} deg)"
            ),
            Invalid::LiftedOutOfReach(e) => write!(f, "the lifted cup is out of reach: {e}"),
        }
    }
}

impl Objective {
    pub fn valid(&self) -> bool {
        self.invalid.is_empty()
    }

    /// The precision requirement of Step 4: valid, no collision amount, balanced within
    /// `precision_balance` N·m, the cup within `precision` m and `precision_tilt_deg`.
    pub fn precise(&self, p: &TwoGradeParams) -> bool {
        self.valid()
            && self.collision <= 0.0
            && self.balance <= p.precision_balance
            && self.distance <= p.precision
            && self.tilt <= p.precision_tilt_deg.to_radians()
    }
}
