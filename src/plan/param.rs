//! Planner parameters, each declared once: its type, default, range and doc in one line
//! of a [`declare_params!`] table, from which the struct, its `Default`, its range check
//! (bad input at load) and its [`Param`] list (what tools show) are all made.

use super::Param;

/// A parameter's value as the range check and the parameter list see it.
pub trait ParamValue {
    fn as_f64(&self) -> f64;
    /// Within `[lo, hi]` (and finite); Err says what is wrong.
    fn within(&self, lo: f64, hi: f64) -> Result<(), String>;
}

impl ParamValue for f64 {
    fn as_f64(&self) -> f64 {
        *self
    }
    fn within(&self, lo: f64, hi: f64) -> Result<(), String> {
        use crate::error::num::short;
        if !self.is_finite() {
            return Err(format!("must be a finite number, got {self}"));
        }
        if *self < lo || *self > hi {
            return Err(format!(
                "must be in [{}, {}], got {}",
                short(lo),
                short(hi),
                short(*self)
            ));
        }
        Ok(())
    }
}

impl ParamValue for usize {
    fn as_f64(&self) -> f64 {
        *self as f64
    }
    fn within(&self, lo: f64, hi: f64) -> Result<(), String> {
        let v = *self as f64;
        if v < lo || v > hi {
            return Err(format!("must be in {lo}..={hi}, got {self}"));
        }
        Ok(())
    }
}

impl ParamValue for bool {
    fn as_f64(&self) -> f64 {
        if *self {
            1.0
        } else {
            0.0
        }
    }
    fn within(&self, _: f64, _: f64) -> Result<(), String> {
        Ok(())
    }
}

/// The smallest value a parameter that must be above zero may take.
pub const ABOVE_ZERO: f64 = 1e-9;

/// rad/s: the slowest mean joint speed a planner may execute its paths at (a 3 rad swing
/// then takes 5 minutes). Slower paths only stretch the run past any duration, and every
/// path sample is work the search pays for.
pub const MIN_EXEC_SPEED: f64 = 0.01;

/// rad: the finest joint step a tree extension or an edge check may take (a link point 0.3 m
/// from the joint moves 0.3 mm). Finer steps add work, not safety.
pub const MIN_JOINT_RESOLUTION: f64 = 1e-3;

/// s: the finest interval a spline is checked at (a worm at its 1 rad/s limit moves 1 mrad
/// between checks). Finer checks add work, not safety.
pub const MIN_CHECK_DT: f64 = 1e-3;

/// Declares a planner's parameter struct: every field with its doc, type, default and
/// range (`name: type = default, from low, to high;`), then, in an optional
/// `order { small <= large; }` block, every pair of fields that bound one another (a
/// minimum and its maximum). It makes the struct (strict serde, every field optional),
/// `Default`, `check()` (every value in its range, every pair in order: a minimum above
/// its maximum is bad input, not a panic in `clamp`) and `declared()` (the [`Param`]
/// list).
macro_rules! declare_params {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $field:ident : $ty:ty = $default:expr, from $lo:expr, to $hi:expr;
            )*
        }
        $( order { $( $small:ident $op:tt $large:ident; )* } )?
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $name {
            /// Every parameter: its name, value, range and doc.
            pub fn declared(&self) -> Vec<$crate::plan::Param> {
                vec![$(
                    $crate::plan::Param {
                        name: stringify!($field),
                        value: $crate::plan::param::ParamValue::as_f64(&self.$field),
                        min: $lo as f64,
                        max: $hi as f64,
                        doc: concat!($($doc),*),
                    },
                )*]
            }

            /// Every pair of fields that bound one another: (smaller, `<=` or `<`, larger).
            pub fn order() -> Vec<(&'static str, &'static str, &'static str)> {
                vec![$($(
                    (stringify!($small), stringify!($op), stringify!($large)),
                )*)?]
            }

            /// Every value within its declared range. Err: the field and what is wrong.
            pub fn check(&self) -> Result<(), (&'static str, String)> {
                $(
                    $crate::plan::param::ParamValue::within(&self.$field, $lo as f64, $hi as f64)
                        .map_err(|m| (stringify!($field), m))?;
                )*
                $($(
                    // Values are finite here (checked above), so `!(a op b)` is the
                    // pair out of order.
                    #[allow(clippy::neg_cmp_op_on_partial_ord)]
                    let out_of_order = !(self.$small $op self.$large);
                    if out_of_order {
                        return Err((
                            stringify!($small),
                            format!(
                                concat!("{} must be ", stringify!($op), " ", stringify!($large), " ({})"),
                                $crate::plan::param::ParamValue::as_f64(&self.$small),
                                $crate::plan::param::ParamValue::as_f64(&self.$large),
                            ),
                        ));
                    }
                )*)?
                Ok(())
            }
        }
    };
}

pub(crate) use declare_params;

/// The declared parameters of a set, for tools.
pub fn list(params: &[Param]) -> String {
    params
        .iter()
        .map(|p| format!("{} = {} [{}, {}]:{}", p.name, p.value, p.min, p.max, p.doc))
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use crate::plan::progressive_ga::{GaParams, VsParams};
    use crate::plan::rrt_connect::RrtParams;
    use crate::plan::two_grade::TwoGradeParams;

    #[test]
    fn every_default_is_inside_its_declared_range() {
        assert_eq!(GaParams::default().check(), Ok(()));
        assert_eq!(VsParams::default().check(), Ok(()));
        assert_eq!(RrtParams::default().check(), Ok(()));
        assert_eq!(TwoGradeParams::default().check(), Ok(()));
    }

    #[test]
    fn a_value_outside_its_range_names_its_field() {
        let p = GaParams {
            pc: 1.5,
            ..GaParams::default()
        };
        assert_eq!(p.check().unwrap_err().0, "pc");
        let p = TwoGradeParams {
            population: 0,
            ..TwoGradeParams::default()
        };
        assert_eq!(p.check().unwrap_err().0, "population");
        // The list tools show has every field, with the range the check uses.
        let d = GaParams::default().declared();
        let pc = d.iter().find(|x| x.name == "pc").unwrap();
        assert_eq!((pc.min, pc.max, pc.value), (0.0, 1.0, 0.8));
    }
}
