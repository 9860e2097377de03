//! The checks of a scenario's `[criteria]`: every list bounded, every limb named one of
//! the robot's, every tolerance and limit a positive length no longer than
//! [`limits::SIZE`] (a tolerance of 1e300 m judges nothing and prints as 304 digits).

use super::*;

impl Validator<'_> {
    /// A length criterion (a tolerance or a limit, m): finite, above 0 (or at least 0
    /// with `zero_ok`), at most [`limits::SIZE`].
    fn length(&self, key: &str, v: f64, zero_ok: bool) -> Result<()> {
        if zero_ok {
            self.non_negative(key, v)?;
        } else {
            self.positive(key, v)?;
        }
        self.within(key, v, 0.0, limits::SIZE)
    }

    /// `[criteria]`: present, not empty, and each entry checked.
    pub(super) fn criteria(&self, f: &ScenarioFile) -> Result<()> {
        let c = f.criteria.as_ref().ok_or_else(|| {
            self.bad(
                "criteria",
                "missing: a scenario without pass/fail criteria would pass trivially",
            )
        })?;
        if c.count() == 0 {
            return Err(self.bad(
                "criteria",
                "is empty: a scenario without pass/fail criteria would pass trivially",
            ));
        }
        let d = limits::DISTANCE;
        for (k, n) in [
            ("cups_held", c.cups_held.as_ref().map_or(0, |l| l.len())),
            ("cup_at", c.cup_at.as_ref().map_or(0, |l| l.len())),
            ("cup_on", c.cup_on.as_ref().map_or(0, |l| l.len())),
        ] {
            self.list(&format!("criteria.{k}"), n, limits::LIST)?;
        }
        if let Some(v) = c.max_body_drift {
            self.length("criteria.max_body_drift", v, false)?;
        }
        if let Some(v) = c.cup_strikes {
            self.positive("criteria.cup_strikes.max_speed", v.max_speed)?;
            self.within(
                "criteria.cup_strikes.max_speed",
                v.max_speed,
                0.0,
                limits::SPEED,
            )?;
            self.length("criteria.cup_strikes.near", v.near, false)?;
            self.within("criteria.cup_strikes.lift_off", v.lift_off, 0.0, 3600.0)?;
        }
        if let Some(v) = c.max_tracking_error_deg {
            self.positive("criteria.max_tracking_error_deg", v)?;
            self.within("criteria.max_tracking_error_deg", v, 0.0, 360.0)?;
        }
        if let Some(l) = &c.cups_held {
            for (i, n) in l.iter().enumerate() {
                self.limb(&format!("criteria.cups_held[{i}]"), n)?;
            }
        }
        if let Some(l) = &c.cup_at {
            for (i, a) in l.iter().enumerate() {
                self.limb(&format!("criteria.cup_at[{i}].limb"), &a.limb)?;
                self.length(
                    &format!("criteria.cup_at[{i}].tolerance"),
                    a.tolerance,
                    false,
                )?;
                for (j, v) in a.offset.iter().enumerate() {
                    self.within(&format!("criteria.cup_at[{i}].offset[{j}]"), *v, -d, d)?;
                }
            }
        }
        if let Some(v) = c.min_clearance {
            self.length("criteria.min_clearance", v, true)?;
        }
        if let Some(v) = c.surface_clearance {
            self.length("criteria.surface_clearance", v, true)?;
        }
        if let Some(l) = &c.cup_on {
            for (i, a) in l.iter().enumerate() {
                self.limb(&format!("criteria.cup_on[{i}].limb"), &a.limb)?;
                self.length(
                    &format!("criteria.cup_on[{i}].tolerance"),
                    a.tolerance,
                    false,
                )?;
                for (j, v) in a.target.iter().enumerate() {
                    self.within(&format!("criteria.cup_on[{i}].target[{j}]"), *v, -d, d)?;
                }
                if a.surface != "floor" && a.surface != "wall" {
                    return Err(self.bad(
                        &format!("criteria.cup_on[{i}].surface"),
                        format!("'{}' is not floor or wall", a.surface),
                    ));
                }
            }
        }
        if let Some(r) = &c.cup_reaches {
            self.limb("criteria.cup_reaches.limb", &r.limb)?;
            self.length("criteria.cup_reaches.tolerance", r.tolerance, false)?;
            for (i, v) in r.target.iter().enumerate() {
                self.within(&format!("criteria.cup_reaches.target[{i}]"), *v, -d, d)?;
            }
        }
        if c.no_cup_lost.is_some() && c.expect_cup_lost.is_some() {
            return Err(self.bad(
                "criteria.expect_cup_lost",
                "contradicts criteria.no_cup_lost: no run could pass",
            ));
        }
        Ok(())
    }
}
