//! Cubic spline interpolation (the paper's Method B, SPEC §5.3: "the joint trajectories
//! are computed by cubic spline interpolation"). A clamped cubic spline through knots
//! (t_i, y_i) of any dimension, with zero velocity at both ends so a motion starts and stops
//! at rest; between the knots it is C² (continuous acceleration).

/// A vector-valued clamped cubic spline.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    /// Knot times (s), strictly increasing.
    t: Vec<f64>,
    /// Knot values, `t.len()` rows of `dim` values.
    y: Vec<Vec<f64>>,
    /// Second derivatives at the knots, same shape as `y`.
    m: Vec<Vec<f64>>,
}

impl CubicSpline {
    /// The clamped spline (zero end velocities) through `points` at `times`. Panics only on
    /// a programming error: fewer than two knots, mismatched lengths or times that do not
    /// increase.
    pub fn clamped(times: &[f64], points: &[Vec<f64>]) -> CubicSpline {
        assert!(times.len() >= 2 && times.len() == points.len());
        assert!(times.windows(2).all(|w| w[1] > w[0]));
        let n = times.len();
        let dim = points[0].len();
        let mut m = vec![vec![0.0; dim]; n];
        let h: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        for d in 0..dim {
            // Tridiagonal system for the second derivatives with y'(t0) = y'(tn) = 0.
            let y: Vec<f64> = points.iter().map(|p| p[d]).collect();
            let mut a = vec![0.0; n];
            let mut b = vec![0.0; n];
            let mut c = vec![0.0; n];
            let mut r = vec![0.0; n];
            b[0] = h[0] / 3.0;
            c[0] = h[0] / 6.0;
            r[0] = (y[1] - y[0]) / h[0];
            for i in 1..n - 1 {
                a[i] = h[i - 1] / 6.0;
                b[i] = (h[i - 1] + h[i]) / 3.0;
                c[i] = h[i] / 6.0;
                r[i] = (y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1];
            }
            a[n - 1] = h[n - 2] / 6.0;
            b[n - 1] = h[n - 2] / 3.0;
            r[n - 1] = -(y[n - 1] - y[n - 2]) / h[n - 2];
            // Thomas algorithm.
            for i in 1..n {
                let w = a[i] / b[i - 1];
                b[i] -= w * c[i - 1];
                r[i] -= w * r[i - 1];
            }
            let mut x = vec![0.0; n];
            x[n - 1] = r[n - 1] / b[n - 1];
            for i in (0..n - 1).rev() {
                x[i] = (r[i] - c[i] * x[i + 1]) / b[i];
            }
            for i in 0..n {
                m[i][d] = x[i];
            }
        }
        CubicSpline {
            t: times.to_vec(),
            y: points.to_vec(),
            m,
        }
    }

    /// Knot times spaced so that no coordinate moves faster on average than `speed` per
    /// second between knots (at least `min_dt` apart), starting at 0. A cubic's peak speed
    /// is about 1.5 × its mean, so `speed` is a mean, not a peak.
    pub fn paced(points: &[Vec<f64>], speed: f64, min_dt: f64) -> CubicSpline {
        let mut times = vec![0.0];
        for w in points.windows(2) {
            let step = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let last = *times.last().unwrap_or(&0.0);
            times.push(last + (step / speed).max(min_dt));
        }
        CubicSpline::clamped(&times, points)
    }

    /// s: the time of the last knot.
    pub fn duration(&self) -> f64 {
        *self.t.last().unwrap_or(&0.0)
    }

    /// Knot times (s).
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    pub fn knots(&self) -> &[Vec<f64>] {
        &self.y
    }

    /// The value at time `t` (clamped to the knot range).
    pub fn at(&self, t: f64) -> Vec<f64> {
        let t = t.clamp(self.t[0], self.duration());
        let i = self
            .t
            .partition_point(|&k| k <= t)
            .clamp(1, self.t.len() - 1)
            - 1;
        let h = self.t[i + 1] - self.t[i];
        let (u, v) = ((self.t[i + 1] - t) / h, (t - self.t[i]) / h);
        (0..self.y[0].len())
            .map(|d| {
                let (m0, m1) = (self.m[i][d], self.m[i + 1][d]);
                m0 * u * u * u * h * h / 6.0
                    + m1 * v * v * v * h * h / 6.0
                    + (self.y[i][d] - m0 * h * h / 6.0) * u
                    + (self.y[i + 1][d] - m1 * h * h / 6.0) * v
            })
            .collect()
    }

    /// Per coordinate, how far it travels over [t0, t1] (its total variation, not the gap
    /// between its ends): exact, summed between the cubic pieces' turning points.
    pub fn variation(&self, t0: f64, t1: f64) -> Vec<f64> {
        let (t0, t1) = (
            t0.clamp(self.t[0], self.duration()),
            t1.clamp(self.t[0], self.duration()),
        );
        let dim = self.y[0].len();
        let mut out = vec![0.0; dim];
        if t1 <= t0 {
            return out;
        }
        for i in 0..self.t.len() - 1 {
            let (a, b) = (self.t[i].max(t0), self.t[i + 1].min(t1));
            if b <= a {
                continue;
            }
            let h = self.t[i + 1] - self.t[i];
            for (d, o) in out.iter_mut().enumerate() {
                let (m0, m1) = (self.m[i][d], self.m[i + 1][d]);
                let (y0, y1) = (self.y[i][d], self.y[i + 1][d]);
                let value = |t: f64| {
                    let (u, v) = ((self.t[i + 1] - t) / h, (t - self.t[i]) / h);
                    m0 * u * u * u * h * h / 6.0
                        + m1 * v * v * v * h * h / 6.0
                        + (y0 - m0 * h * h / 6.0) * u
                        + (y1 - m1 * h * h / 6.0) * v
                };
                // y'(v) = A v² + B v + C in v = (t − t_i)/h.
                let qa = h * (m1 - m0) / 2.0;
                let qb = h * m0;
                let qc = -h * m0 / 2.0 + (y1 - y0) / h - h * (m1 - m0) / 6.0;
                let mut cuts = vec![a, b];
                let roots: Vec<f64> = if qa.abs() > 1e-300 {
                    let disc = qb * qb - 4.0 * qa * qc;
                    if disc >= 0.0 {
                        let r = disc.sqrt();
                        vec![(-qb - r) / (2.0 * qa), (-qb + r) / (2.0 * qa)]
                    } else {
                        Vec::new()
                    }
                } else if qb.abs() > 1e-300 {
                    vec![-qc / qb]
                } else {
                    Vec::new()
                };
                for v in roots {
                    let t = self.t[i] + v * h;
                    if t > a && t < b {
                        cuts.push(t);
                    }
                }
                cuts.sort_by(f64::total_cmp);
                *o += cuts
                    .windows(2)
                    .map(|w| (value(w[1]) - value(w[0])).abs())
                    .sum::<f64>();
            }
        }
        out
    }

    /// The first derivative at `t` (per second).
    pub fn velocity(&self, t: f64) -> Vec<f64> {
        let dt = 1e-6;
        let (a, b) = (self.at(t - dt), self.at(t + dt));
        a.iter()
            .zip(&b)
            .map(|(a, b)| (b - a) / (2.0 * dt))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_through_its_knots_and_starts_and_stops_at_rest() {
        let pts = vec![
            vec![0.0, 1.0],
            vec![1.0, 3.0],
            vec![0.5, -1.0],
            vec![2.0, 0.0],
        ];
        let s = CubicSpline::clamped(&[0.0, 1.0, 2.5, 3.0], &pts);
        for (t, p) in [0.0, 1.0, 2.5, 3.0].iter().zip(&pts) {
            let v = s.at(*t);
            assert!((v[0] - p[0]).abs() < 1e-12 && (v[1] - p[1]).abs() < 1e-12);
        }
        for t in [1e-5, 3.0 - 1e-5] {
            assert!(s.velocity(t).iter().all(|v| v.abs() < 1e-3), "{t}");
        }
    }

    #[test]
    fn variation_is_the_travel_between_turning_points() {
        let pts = vec![vec![0.0], vec![1.0], vec![-0.5], vec![2.0]];
        let s = CubicSpline::clamped(&[0.0, 1.0, 2.5, 3.0], &pts);
        // Independently: the sum of |Δ| over 200,000 samples (monotone pieces between them).
        let dense = |t0: f64, t1: f64| {
            let n = 200_000;
            (0..n)
                .map(|k| {
                    let a = t0 + (t1 - t0) * k as f64 / n as f64;
                    let b = t0 + (t1 - t0) * (k + 1) as f64 / n as f64;
                    (s.at(b)[0] - s.at(a)[0]).abs()
                })
                .sum::<f64>()
        };
        for (t0, t1) in [(0.0, 3.0), (0.3, 2.9), (1.2, 1.4), (2.6, 3.0)] {
            let v = s.variation(t0, t1)[0];
            assert!((v - dense(t0, t1)).abs() < 1e-9, "{t0}..{t1}: {v}");
        }
        // At least the travel through the knots (1 + 1.5 + 2.5).
        assert!(s.variation(0.0, 3.0)[0] >= 5.0 - 1e-12);
    }

    #[test]
    fn two_knots_give_the_cubic_hermite_blend() {
        let s = CubicSpline::clamped(&[0.0, 2.0], &[vec![1.0], vec![3.0]]);
        for k in 0..=10 {
            let u: f64 = k as f64 / 10.0;
            let want = 1.0 + 2.0 * (3.0 * u * u - 2.0 * u * u * u);
            assert!((s.at(2.0 * u)[0] - want).abs() < 1e-12);
        }
    }

    #[test]
    fn reproduces_a_cubic_with_zero_end_slopes_exactly() {
        // y = 3t² − 2t³ on [0, 1] has y'(0) = y'(1) = 0: the spline through any samples of it
        // is that cubic.
        let f = |t: f64| 3.0 * t * t - 2.0 * t * t * t;
        let ts = [0.0, 0.3, 0.45, 0.8, 1.0];
        let pts: Vec<Vec<f64>> = ts.iter().map(|&t| vec![f(t)]).collect();
        let s = CubicSpline::clamped(&ts, &pts);
        for k in 0..=20 {
            let t = k as f64 / 20.0;
            assert!((s.at(t)[0] - f(t)).abs() < 1e-12, "t = {t}");
        }
    }
}
