//! What the executor reports: a step started.

/// A step as the log names it.
#[derive(Debug, Clone, PartialEq)]
pub enum StepLabel {
    /// A body shift of `distance` m and `angle` rad over `duration` s.
    Shift {
        distance: f64,
        angle: f64,
        duration: f64,
    },
    Release {
        limb: String,
    },
    Wait {
        duration: f64,
    },
    Swing {
        limb: String,
        duration: f64,
    },
    Attach {
        limb: String,
    },
}

/// Something the executor did.
#[derive(Debug, Clone, PartialEq)]
pub enum ExecEvent {
    /// A step started.
    Started(StepLabel),
}

impl std::fmt::Display for ExecEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExecEvent::Started(s) => match s {
                StepLabel::Shift {
                    distance,
                    angle,
                    duration,
                } => write!(
                    f,
                    "shift the body ({:.1} mm, {:.1} deg, {duration:.1} s)",
                    distance * 1e3,
                    angle.to_degrees()
                ),
                StepLabel::Release { limb } => write!(f, "release cup {limb}"),
                StepLabel::Wait { duration } => write!(f, "hold {duration} s"),
                StepLabel::Swing { limb, duration } => {
                    write!(f, "swing cup {limb} ({duration:.1} s)")
                }
                StepLabel::Attach { limb } => write!(f, "attach cup {limb} (vacuum on)"),
            },
        }
    }
}
