//! The second grade of Method B: virtual compliance (SPEC §5.4, paper eqs. 13–16,
//! Figs. 11–14). Contact spheres on the moving limb's bars feel a virtual repulsion from
//! every perceived obstacle, F_ij = 1/d^a (eq. 15, d in mm, a = 2), summed per bar
//! (eq. 14, six spheres a bar) and turned into a virtual torque T_i = F_i·h (eq. 13, h the
//! distance in mm from the obstacle's centre to the bar). A Mamdani fuzzy controller maps
//! (T1, T2, T3) to corrections Δθ3…Δθ7 of the paper's joints. Its membership functions and
//! rule base are data (`models/compliance.toml`), not code.
//!
//! Interpretations of the paper (README, "Method B"):
//! - Bars: bar 1 is the shank, bar 2 the thigh, bar 3 the coxa (the paper's R3 answers a
//!   big T1 with the knee, R2 a T2 with the hip pitch, R1 a big T3 with the hip yaw alone).
//! - d is the gap from a contact sphere's surface to the obstacle's surface, floored at
//!   `min_distance_mm` (eq. 15 diverges at contact).
//! - The paper's output labels "MS", "MB" and "Z" are not among its nine output sets; we
//!   read them as PS, PM and ZE.
//! - A positive Δθ turns its joint the way that increases clearance: the sign of the
//!   derivative of Σ d^−a (the virtual potential) with respect to the joint, computed
//!   analytically from the joint axes. θ4 and θ5 both map to the hip pitch, θ6 and θ7 to
//!   the knee (the sidecar's `paper_joint_map`); a joint driven by two paper joints takes
//!   their mean.
//! - Eq. 14's "composition" of a bar's sphere forces is the rule file's `resultant`: "sum"
//!   adds their magnitudes, "vector" adds them as vectors (each along the direction from
//!   the obstacle to its sphere, Fig. 12) and takes the length of the resultant.
//! - AND is the minimum. The rule file's `defuzzify` says how the fired rules become one
//!   Δθ per joint: "centroid" (Mamdani: clipped sets aggregated by the maximum, the
//!   centroid of the aggregate on a sampled universe) or "weighted" (each fired rule's set
//!   centroid weighted by its firing strength; the strength short of 1, when the fired
//!   rules' strengths sum to less, votes for no correction, so a weakly fired rule gives a
//!   small correction).

use crate::error::{BadInput, Result};
use crate::kin::check::KnownObstacle;
use crate::kin::distance::Convex;
use crate::model::RobotModel;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A trapezoidal membership function [a, b, c, d]: 0 below a, rising to 1 at b, 1 to c,
/// falling to 0 at d. b = c is a triangle; a = b or c = d a shoulder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzySet {
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub d: f64,
}

impl FuzzySet {
    /// Membership of `x`, in [0, 1].
    pub fn mu(&self, x: f64) -> f64 {
        if x < self.a || x > self.d {
            0.0
        } else if x < self.b {
            (x - self.a) / (self.b - self.a)
        } else if x <= self.c {
            1.0
        } else {
            (self.d - x) / (self.d - self.c)
        }
    }
}

/// One rule: IF T1 = when[0] AND T2 = when[1] AND T3 = when[2] THEN Δθ_k = set.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub name: String,
    /// Input set per bar; None matches any value.
    pub when: [Option<usize>; 3],
    /// (paper joint number, output set).
    pub then: Vec<(u8, usize)>,
}

/// How eq. 14 composes the sphere forces of one bar into its resultant F_i.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Resultant {
    /// F_i = Σ_j |F_ij|: the magnitudes added (every sphere pushes the same way).
    #[default]
    Sum,
    /// F_i = |Σ_j F_ij n_ij|, n_ij the unit vector from the obstacle to sphere j: the
    /// paper's composition of forces (Fig. 12). Spheres pushed from opposite sides cancel.
    Vector,
}

impl Resultant {
    /// Eq. 14: the resultant of a bar's sphere forces `forces` (each F_ij n_ij, 1/mm²).
    pub fn compose(self, forces: &[Vector3<f64>]) -> f64 {
        match self {
            Resultant::Sum => forces.iter().map(|f| f.norm()).sum(),
            Resultant::Vector => forces.iter().sum::<Vector3<f64>>().norm(),
        }
    }
}

/// How the fired rules' output sets become one Δθ per joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Defuzzify {
    /// Mamdani: each rule clips its set at its strength, the clipped sets aggregate by the
    /// maximum, Δθ is the aggregate's centroid. One fired set gives its centroid whatever
    /// its strength.
    #[default]
    Centroid,
    /// Σ α_r c_r / max(1, Σ α_r) over the rules that speak for the joint (c_r the centroid
    /// of the rule's set, α_r its strength): the strength short of 1 votes for Δθ = 0, so
    /// the correction grows with the strength.
    Weighted,
}

/// The controller's data: eq. 15's constants, the input and output sets and the rules.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleBase {
    /// a of eq. 15.
    pub exponent: f64,
    /// Eq. 14: how a bar's sphere forces compose.
    pub resultant: Resultant,
    pub defuzzify: Defuzzify,
    /// mm, the smallest d used in eq. 15.
    pub min_distance_mm: f64,
    /// m: obstacles farther than this from every sphere exert nothing (an efficiency
    /// cut-off; at 0.2 m a sphere's force is 2.5e-5 /mm²).
    pub range: f64,
    /// Link-name suffixes of bars 1, 2, 3.
    pub bars: [String; 3],
    /// Input sets (T, 1/mm) by name, in file order.
    pub input: Vec<(String, FuzzySet)>,
    /// Output sets (Δθ, degrees per control tick) by name, in file order.
    pub output: Vec<(String, FuzzySet)>,
    pub rules: Vec<Rule>,
    /// The sampled output universe, each output set's membership on it, and each output
    /// set's centroid on it (degrees).
    grid: Vec<f64>,
    table: Vec<Vec<f64>>,
    centroids: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RuleFile {
    exponent: f64,
    min_distance_mm: f64,
    range: f64,
    bars: [String; 3],
    #[serde(default)]
    resultant: Resultant,
    #[serde(default)]
    defuzzify: Defuzzify,
    #[serde(default = "default_samples")]
    samples: usize,
    input: BTreeMap<String, [f64; 4]>,
    output: BTreeMap<String, [f64; 4]>,
    rule: Vec<RuleSpec>,
}

fn default_samples() -> usize {
    201
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RuleSpec {
    name: String,
    when: [String; 3],
    then: BTreeMap<String, String>,
}

/// The five input sets of the paper (Fig. 14), in order of growing torque.
pub const INPUT_SETS: [&str; 5] = ["ZE", "SE", "S", "M", "B"];
/// The nine output sets of the paper (Fig. 13).
pub const OUTPUT_SETS: [&str; 9] = ["NB", "NM", "NS", "NZ", "ZE", "PZ", "PS", "PM", "PB"];

impl RuleBase {
    /// Reads and validates a rule file.
    pub fn load(path: &Path) -> Result<RuleBase> {
        let text = crate::error::read_text(path, 1 << 20)?;
        RuleBase::parse(path, &text)
    }

    /// Parses `text` as if read from `path`: every set named in a rule must exist, the
    /// input sets must be the paper's five and the output sets its nine, each set's points
    /// must be ordered.
    pub fn parse(path: &Path, text: &str) -> Result<RuleBase> {
        let f: RuleFile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].lines().count().max(1))
                .unwrap_or(0);
            BadInput::new(path, format!("line {line}"), e.message().to_string())
        })?;
        let bad =
            |k: String, p: String| -> crate::error::Error { BadInput::new(path, k, p).into() };
        for (k, v, lo) in [
            ("exponent", f.exponent, 1.0),
            ("min_distance_mm", f.min_distance_mm, 0.0),
            ("range", f.range, 0.0),
        ] {
            if !v.is_finite() || v <= lo {
                return Err(bad(k.into(), format!("must be a finite number above {lo}")));
            }
        }
        if !(11..=100_001).contains(&f.samples) {
            return Err(bad("samples".into(), "must be in 11..=100001".into()));
        }
        let sets = |table: &BTreeMap<String, [f64; 4]>,
                    names: &[&str],
                    section: &str|
         -> Result<Vec<(String, FuzzySet)>> {
            for k in table.keys() {
                if !names.contains(&k.as_str()) {
                    return Err(bad(
                        format!("{section}.{k}"),
                        format!("unknown set; the sets are {}", names.join(", ")),
                    ));
                }
            }
            names
                .iter()
                .map(|n| {
                    let p = table
                        .get(*n)
                        .ok_or_else(|| bad(format!("{section}.{n}"), "missing".into()))?;
                    if p.iter().any(|x| !x.is_finite()) || p.windows(2).any(|w| w[1] < w[0]) {
                        return Err(bad(
                            format!("{section}.{n}"),
                            "points must be finite and non-decreasing [a, b, c, d]".into(),
                        ));
                    }
                    Ok((
                        n.to_string(),
                        FuzzySet {
                            a: p[0],
                            b: p[1],
                            c: p[2],
                            d: p[3],
                        },
                    ))
                })
                .collect()
        };
        let input = sets(&f.input, &INPUT_SETS, "input")?;
        let output = sets(&f.output, &OUTPUT_SETS, "output")?;
        let mut rules = Vec::with_capacity(f.rule.len());
        for (i, r) in f.rule.iter().enumerate() {
            let mut when = [None; 3];
            for (k, w) in r.when.iter().enumerate() {
                if w != "any" {
                    when[k] = Some(input.iter().position(|(n, _)| n == w).ok_or_else(|| {
                        bad(
                            format!("rule[{i}].when[{k}]"),
                            format!("'{w}' is not an input set or 'any'"),
                        )
                    })?);
                }
            }
            let mut then = Vec::new();
            for (joint, set) in &r.then {
                let n: u8 = joint
                    .strip_prefix("theta")
                    .and_then(|s| s.parse().ok())
                    .filter(|n| (3..=7).contains(n))
                    .ok_or_else(|| {
                        bad(
                            format!("rule[{i}].then.{joint}"),
                            "keys are theta3 … theta7".into(),
                        )
                    })?;
                let s = output.iter().position(|(o, _)| o == set).ok_or_else(|| {
                    bad(
                        format!("rule[{i}].then.{joint}"),
                        format!("'{set}' is not an output set"),
                    )
                })?;
                then.push((n, s));
            }
            rules.push(Rule {
                name: r.name.clone(),
                when,
                then,
            });
        }
        if rules.is_empty() {
            return Err(bad("rule".into(), "the rule base is empty".into()));
        }
        let lo = output.iter().map(|(_, s)| s.a).fold(f64::MAX, f64::min);
        let hi = output.iter().map(|(_, s)| s.d).fold(f64::MIN, f64::max);
        let grid: Vec<f64> = (0..f.samples)
            .map(|k| lo + (hi - lo) * k as f64 / (f.samples - 1) as f64)
            .collect();
        let table: Vec<Vec<f64>> = output
            .iter()
            .map(|(_, s)| grid.iter().map(|&x| s.mu(x)).collect())
            .collect();
        let centroids = table
            .iter()
            .zip(&output)
            .map(|(m, (_, s))| {
                let den: f64 = m.iter().sum();
                if den > 0.0 {
                    m.iter().zip(&grid).map(|(m, x)| m * x).sum::<f64>() / den
                } else {
                    // A set narrower than the grid step: its point.
                    s.b
                }
            })
            .collect();
        Ok(RuleBase {
            exponent: f.exponent,
            resultant: f.resultant,
            defuzzify: f.defuzzify,
            min_distance_mm: f.min_distance_mm,
            range: f.range,
            bars: f.bars,
            input,
            output,
            rules,
            grid,
            table,
            centroids,
        })
    }

    /// Membership of `t` in each input set, in file order.
    pub fn fuzzify(&self, t: f64) -> Vec<f64> {
        self.input.iter().map(|(_, s)| s.mu(t)).collect()
    }

    /// Fuzzy inference for bar torques `t` (1/mm): each rule's firing strength (min of
    /// its antecedents) and, per paper joint, Δθ by [`RuleBase::defuzzify`] (degrees; 0
    /// when no rule speaks for a joint).
    pub fn infer(&self, t: [f64; 3]) -> Inference {
        crate::kin::work::inference();
        let mu: Vec<Vec<f64>> = t.iter().map(|&x| self.fuzzify(x)).collect();
        let mut strength = [[0.0f64; 9]; 5];
        // Per paper joint: Σ α_r c_r and Σ α_r (the weighted defuzzification).
        let mut weighted = [(0.0f64, 0.0f64); 5];
        let mut fired = Vec::new();
        for r in &self.rules {
            let alpha = (0..3)
                .map(|k| r.when[k].map(|s| mu[k][s]).unwrap_or(1.0))
                .fold(1.0, f64::min);
            if alpha <= 0.0 {
                continue;
            }
            fired.push((r.name.clone(), alpha));
            for &(joint, set) in &r.then {
                let k = (joint - 3) as usize;
                let s = &mut strength[k][set];
                *s = s.max(alpha);
                weighted[k].0 += alpha * self.centroids[set];
                weighted[k].1 += alpha;
            }
        }
        let mut dtheta = [0.0; 5];
        if self.defuzzify == Defuzzify::Weighted {
            for (out, (num, den)) in dtheta.iter_mut().zip(weighted) {
                if den > 0.0 {
                    *out = num / den.max(1.0);
                }
            }
            return Inference { fired, dtheta };
        }
        for (k, out) in dtheta.iter_mut().enumerate() {
            let (mut num, mut den) = (0.0, 0.0);
            for (g, &x) in self.grid.iter().enumerate() {
                let mut m = 0.0f64;
                for (s, &alpha) in strength[k].iter().enumerate() {
                    if alpha > 0.0 {
                        m = m.max(alpha.min(self.table[s][g]));
                    }
                }
                num += m * x;
                den += m;
            }
            if den > 0.0 {
                *out = num / den;
            }
        }
        Inference { fired, dtheta }
    }
}

/// The result of one inference.
#[derive(Debug, Clone, PartialEq)]
pub struct Inference {
    /// (rule name, firing strength) of every rule with a non-zero strength.
    pub fired: Vec<(String, f64)>,
    /// Δθ3 … Δθ7 (degrees, positive = toward more clearance).
    pub dtheta: [f64; 5],
}

/// One compliance tick, as logged on `/compliance`.
#[derive(Debug, Clone, PartialEq)]
pub struct ComplianceTick {
    /// Virtual bar torques T1–T3 (eq. 13, 1/mm).
    pub torque: [f64; 3],
    /// Resultant forces F1–F3 (eq. 14, 1/mm²).
    pub force: [f64; 3],
    pub fired: Vec<(String, f64)>,
    /// Δθ3 … Δθ7 (degrees).
    pub dtheta: [f64; 5],
    /// The correction applied to the moving limb's hip yaw, hip pitch and knee (rad).
    pub dq: [f64; 3],
    /// m, the moving limb's clearance to the obstacles (sphere model) the second grade
    /// saw this tick, and the rate it set the spline's clock to (1 = as planned); NaN
    /// and 1 from [`Compliance::tick`] alone (the planner fills them in).
    pub clearance: f64,
    pub rate: f64,
}

/// The virtual compliance of one moving limb.
#[derive(Debug, Clone)]
pub struct Compliance {
    pub rules: RuleBase,
    limb: usize,
    /// Per bar: the contact spheres (indices into the model's list).
    spheres: [Vec<usize>; 3],
    /// Per role (yaw, pitch, knee): the paper joints mapped to it.
    roles: [Vec<u8>; 3],
}

impl Compliance {
    pub fn new(model: &RobotModel, rules: RuleBase, limb: usize) -> Compliance {
        let lname = &model.limbs[limb].name;
        let spheres = std::array::from_fn(|b| {
            let link = format!("{lname}_{}", rules.bars[b]);
            model
                .contact_spheres
                .iter()
                .enumerate()
                .filter(|(_, s)| model.links[s.link].name == link)
                .map(|(i, _)| i)
                .collect()
        });
        let roles = std::array::from_fn(|r| {
            model
                .paper_joint_map
                .iter()
                .filter(|(_, role)| *role == r)
                .map(|(n, _)| *n)
                .collect()
        });
        Compliance {
            rules,
            limb,
            spheres,
            roles,
        }
    }

    /// Bar forces and torques (eqs. 13–15) and, per role joint, the derivative of the
    /// virtual potential Σ d^−a (1/mm^a per rad): its negative points toward clearance.
    pub fn loads(
        &self,
        model: &RobotModel,
        poses: &[Isometry3<f64>],
        obstacles: &[KnownObstacle],
    ) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let a = self.rules.exponent;
        let limb = &model.limbs[self.limb];
        // World axis and point of each worm joint of the limb.
        let joints: [(Vector3<f64>, Vector3<f64>); 3] = std::array::from_fn(|k| {
            let jt = &model.joints[limb.worm[k]];
            let p = &poses[jt.child];
            (p.rotation * jt.axis.into_inner(), p.translation.vector)
        });
        let (mut force, mut torque, mut grad) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        // One bar's sphere forces from one obstacle (F_ij n_ij).
        let mut parts: Vec<Vector3<f64>> = Vec::with_capacity(8);
        for (bar, list) in self.spheres.iter().enumerate() {
            if list.is_empty() {
                continue;
            }
            let centre = |i: usize| {
                let s = &model.contact_spheres[i];
                (poses[s.link] * Point3::from(s.center)).coords
            };
            let (p0, p1) = (centre(list[0]), centre(list[list.len() - 1]));
            // Joints upstream of the bar: yaw moves bar 3 (coxa) and everything beyond it.
            let moved_by = 3 - bar;
            for o in obstacles {
                let shape = Convex::of_parry(o.shape.as_ref());
                parts.clear();
                for &i in list {
                    let s = &model.contact_spheres[i];
                    let c = centre(i);
                    let (q, inside) = shape.project_point(&o.pose, &c);
                    let gap = (c - q).norm() - s.radius;
                    if gap > self.rules.range {
                        continue;
                    }
                    let d = (gap * 1e3).max(self.rules.min_distance_mm);
                    let f = d.powf(-a);
                    // n: the way out of the obstacle, the sphere's force direction.
                    let n = if inside { q - c } else { c - q };
                    let n = n.try_normalize(1e-12).unwrap_or_else(Vector3::z);
                    parts.push(n * f);
                    // ∂(d^−a)/∂θ = −a d^(−a−1) ∂d/∂θ, ∂d/∂θ = n·(axis × (c − p)) (mm/rad).
                    for (k, (axis, p)) in joints.iter().enumerate().take(moved_by) {
                        let dd = n.dot(&axis.cross(&(c - p))) * 1e3;
                        grad[k] += -a * d.powf(-a - 1.0) * dd;
                    }
                }
                let f_bar = self.rules.resultant.compose(&parts);
                if f_bar > 0.0 {
                    let oc = o.pose.translation.vector;
                    let h = distance_to_segment(&oc, &p0, &p1) * 1e3;
                    force[bar] += f_bar;
                    torque[bar] += f_bar * h;
                }
            }
        }
        (force, torque, grad)
    }

    /// One tick: loads, inference, and the joint corrections (rad) for the limb's hip yaw,
    /// hip pitch and knee.
    pub fn tick(
        &self,
        model: &RobotModel,
        poses: &[Isometry3<f64>],
        obstacles: &[KnownObstacle],
    ) -> ComplianceTick {
        let (force, torque, grad) = self.loads(model, poses, obstacles);
        let inf = self.rules.infer(torque);
        let dq = std::array::from_fn(|r| {
            let nums = &self.roles[r];
            if nums.is_empty() || grad[r] == 0.0 {
                return 0.0;
            }
            let mean = nums
                .iter()
                .map(|n| inf.dtheta[(*n - 3) as usize])
                .sum::<f64>()
                / nums.len() as f64;
            -grad[r].signum() * mean.to_radians()
        });
        ComplianceTick {
            torque,
            force,
            fired: inf.fired,
            dtheta: inf.dtheta,
            dq,
            clearance: f64::NAN,
            rate: 1.0,
        }
    }
}

fn distance_to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let u = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * u)).norm()
}
