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
    /// A step ended with its end conditions met: every cup the plan holds on holding, the
    /// body `drift` m from its planned pose, and for an attach the face `attach_error` m
    /// from its target.
    Finished {
        step: StepLabel,
        drift: f64,
        attach_error: Option<f64>,
    },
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
            ExecEvent::Finished {
                step,
                drift,
                attach_error,
            } => {
                let what = match step {
                    StepLabel::Shift { .. } => "shift".to_string(),
                    StepLabel::Release { limb } => format!("release of cup {limb}"),
                    StepLabel::Wait { .. } => "hold".to_string(),
                    StepLabel::Swing { limb, .. } => format!("swing of cup {limb}"),
                    StepLabel::Attach { limb } => format!("attach of cup {limb}"),
                };
                write!(f, "{what} done: body {:.2} mm from its plan", drift * 1e3)?;
                if let Some(e) = attach_error {
                    write!(f, ", face {:.2} mm from its target", e * 1e3)?;
                }
                Ok(())
            }
        }
    }
}
