//! Suction cups: states, surfaces, and the holding limits read off the cup's fixed joint.

use crate::model::CupParams;
use crate::world::CupMode;
use nalgebra::{UnitQuaternion, Vector3};
use rapier3d::prelude::{ImpulseJointHandle, RigidBodyHandle};

/// A steel plane a cup can grip.
#[derive(Debug, Clone)]
pub struct Surface {
    pub name: String,
    pub body: RigidBodyHandle,
    /// A point of the plane (world, m).
    pub point: Vector3<f64>,
    /// Outward unit normal (world).
    pub normal: Vector3<f64>,
    /// Half extents of the plane in its two in-plane directions (m).
    pub half_extent: [f64; 2],
    /// Centre of the plane's extent (world, m).
    pub center: Vector3<f64>,
}

impl Surface {
    /// Signed distance of a point from the plane (m), positive on the outward side.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.point).dot(&self.normal)
    }

    /// Whether the point's projection lies on the plate.
    pub fn within_extent(&self, p: &Vector3<f64>) -> bool {
        let d = p - self.center;
        let t = d - self.normal * d.dot(&self.normal);
        // The two in-plane axes: for a horizontal plate x and y, for a wall y and z.
        let (u, v) = if self.normal.z.abs() > 0.5 {
            (Vector3::x(), Vector3::y())
        } else {
            (Vector3::y(), Vector3::z())
        };
        t.dot(&u).abs() <= self.half_extent[0] && t.dot(&v).abs() <= self.half_extent[1]
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CupState {
    /// Vacuum off, not touching or not gripping.
    Free,
    /// Vacuum on, waiting for the attach conditions.
    Armed,
    /// Conditions hold since `since` (s); vacuum building on surface `surface`.
    Attaching { since: f64, surface: usize },
    /// Held by a fixed joint to surface `surface`.
    Attached {
        joint: ImpulseJointHandle,
        surface: usize,
    },
    /// Let go because a holding limit was exceeded.
    Lost,
}

impl CupState {
    /// The state without its physics handles.
    pub fn mode(&self) -> CupMode {
        match self {
            CupState::Free => CupMode::Free,
            CupState::Armed => CupMode::Armed,
            CupState::Attaching { .. } => CupMode::Attaching,
            CupState::Attached { .. } => CupMode::Attached,
            CupState::Lost => CupMode::Lost,
        }
    }

    /// The surface it holds on or is attaching to.
    pub fn surface(&self) -> Option<usize> {
        match self {
            CupState::Attaching { surface, .. } | CupState::Attached { surface, .. } => {
                Some(*surface)
            }
            _ => None,
        }
    }

    pub fn name(&self) -> &'static str {
        self.mode().name()
    }
}

/// Which holding limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadKind {
    PullOff,
    Shear,
    Peel,
}

impl LoadKind {
    pub fn name(&self) -> &'static str {
        match self {
            LoadKind::PullOff => "pull-off force",
            LoadKind::Shear => "shear force",
            LoadKind::Peel => "peel moment",
        }
    }
    pub fn unit(&self) -> &'static str {
        match self {
            LoadKind::Peel => "N·m",
            _ => "N",
        }
    }
}

/// The load a held cup carries (what the vacuum must resist).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CupLoad {
    /// N pulling the cup off the surface (0 when pressed on).
    pub pull: f64,
    /// N pressing the cup onto the surface (0 when pulled): not a holding limit, but the
    /// load the stance puts through the cup.
    pub press: f64,
    /// N in the surface plane.
    pub shear: f64,
    /// N·m about axes in the surface plane.
    pub peel: f64,
    /// N, the force the plate (vacuum and contact through the joint) exerts on the cup,
    /// world frame: the held cups' forces carry the robot's weight at rest.
    pub force: Vector3<f64>,
    /// N·m, the plate's moment on the cup about the face centre, world frame.
    pub moment: Vector3<f64>,
}

impl CupLoad {
    /// From the joint's force and moment in its frame 1, whose x axis points into the
    /// surface. rapier reports the impulse acting on body 1 (the surface); the cup gets
    /// the opposite. The vacuum pulls the cup back on when the force on the cup points
    /// into the surface (+x): pull = max(0, −f.x). `frame1` turns frame 1 into the world.
    pub fn from_frame1(
        f: &Vector3<f64>,
        m: &Vector3<f64>,
        frame1: &UnitQuaternion<f64>,
    ) -> CupLoad {
        CupLoad {
            pull: (-f.x).max(0.0),
            press: f.x.max(0.0),
            shear: (f.y * f.y + f.z * f.z).sqrt(),
            peel: (m.y * m.y + m.z * m.z).sqrt(),
            force: frame1 * -f,
            moment: frame1 * -m,
        }
    }

    pub fn max(&self, o: &CupLoad) -> CupLoad {
        CupLoad {
            pull: self.pull.max(o.pull),
            press: self.press.max(o.press),
            shear: self.shear.max(o.shear),
            peel: self.peel.max(o.peel),
            force: if o.force.norm() > self.force.norm() {
                o.force
            } else {
                self.force
            },
            moment: if o.moment.norm() > self.moment.norm() {
                o.moment
            } else {
                self.moment
            },
        }
    }

    /// The first limit exceeded, with the load and the limit.
    pub fn exceeded(&self, p: &CupParams) -> Option<(LoadKind, f64, f64)> {
        if self.pull > p.pull_off {
            Some((LoadKind::PullOff, self.pull, p.pull_off))
        } else if self.shear > p.shear {
            Some((LoadKind::Shear, self.shear, p.shear))
        } else if self.peel > p.peel {
            Some((LoadKind::Peel, self.peel, p.peel))
        } else {
            None
        }
    }
}

/// One suction cup's run state.
#[derive(Debug, Clone)]
pub struct Cup {
    pub limb: String,
    pub state: CupState,
    /// Load over the last `CupParams::load_window` (the mean joint force and moment).
    pub load: CupLoad,
    /// Largest load seen while held (`force`, `moment`: the largest one).
    pub peak: CupLoad,
    /// Where the face was put on the surface at the last attach (world, m).
    pub attached_at: Option<Vector3<f64>>,
    /// Where the ankle centre was at the last attach (world, m): stance IK holds it there.
    pub ankle_at: Option<Vector3<f64>>,
    /// The hold's frame at the last attach (world): origin the face centre, x into the
    /// plate.
    pub frame: Option<nalgebra::Isometry3<f64>>,
    /// The load that broke it, if it was lost.
    pub lost: Option<(LoadKind, f64)>,
    /// The surface the cup touched at the last step while not held (a strike starts when
    /// this goes from none to some).
    pub touching: Option<usize>,
    /// Physics steps left in which a just-released (or lost) cup counts as still resting
    /// where it held: its contacts with the plate come back a step after the joint goes.
    pub(super) resting: u32,
    /// The joint's force and moment (frame 1) of the last steps, newest last: `load` is
    /// read off their mean (`CupParams::load_window`).
    window: std::collections::VecDeque<(Vector3<f64>, Vector3<f64>)>,
}

impl Cup {
    pub fn new(limb: &str) -> Cup {
        Cup {
            limb: limb.to_string(),
            state: CupState::Free,
            load: CupLoad::default(),
            peak: CupLoad::default(),
            attached_at: None,
            ankle_at: None,
            frame: None,
            lost: None,
            touching: None,
            resting: 0,
            window: std::collections::VecDeque::new(),
        }
    }

    /// Takes this step's joint force and moment (frame 1) and returns the load over the
    /// last `steps` steps: the mean force and moment, so a one-substep solver transient
    /// counts for what it lasts. `frame1` turns frame 1 into the world.
    pub fn push_load(
        &mut self,
        f: Vector3<f64>,
        m: Vector3<f64>,
        frame1: &UnitQuaternion<f64>,
        steps: usize,
    ) -> CupLoad {
        self.window.push_back((f, m));
        while self.window.len() > steps.max(1) {
            self.window.pop_front();
        }
        let n = self.window.len() as f64;
        let (sf, sm) = self
            .window
            .iter()
            .fold((Vector3::zeros(), Vector3::zeros()), |(a, b), (f, m)| {
                (a + f, b + m)
            });
        CupLoad::from_frame1(&(sf / n), &(sm / n), frame1)
    }

    /// Forgets the load history (the cup is not held).
    pub fn clear_load(&mut self) {
        self.window.clear();
        self.load = CupLoad::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_load_is_the_mean_over_the_window() {
        let id = UnitQuaternion::identity();
        let mut cup = Cup::new("a");
        let quiet = Vector3::new(0.0, 0.0, 1.0);
        let spike = Vector3::new(0.0, 0.0, 11.0);
        // Four quiet steps and one spike of 11 N·m peel: 3 N·m over five steps.
        for _ in 0..4 {
            cup.push_load(Vector3::zeros(), quiet, &id, 5);
        }
        let l = cup.push_load(Vector3::zeros(), spike, &id, 5);
        assert!((l.peel - 3.0).abs() < 1e-12, "{l:?}");
        // The oldest step leaves the window: four quiet ones and the spike stay.
        let l = cup.push_load(Vector3::zeros(), quiet, &id, 5);
        assert!((l.peel - 3.0).abs() < 1e-12, "{l:?}");
        // Force components are averaged before the split into pull and press.
        let mut cup = Cup::new("b");
        cup.push_load(Vector3::new(-10.0, 0.0, 0.0), Vector3::zeros(), &id, 2);
        let l = cup.push_load(Vector3::new(4.0, 0.0, 0.0), Vector3::zeros(), &id, 2);
        assert_eq!((l.pull, l.press), (3.0, 0.0));
        cup.clear_load();
        let l = cup.push_load(Vector3::new(4.0, 0.0, 0.0), Vector3::zeros(), &id, 2);
        assert_eq!((l.pull, l.press), (0.0, 4.0));
    }
}
