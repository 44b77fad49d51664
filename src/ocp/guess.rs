//! Initial guess: a jerk-limited time scaling along a polyline of configurations.
//!
//! Every segment `a -> b` of the polyline is traversed as `q(t) = a + s(t) (b - a)` with a
//! rest-to-rest, time-optimal, jerk-limited profile `s: 0 -> 1` (the 7-phase S-curve) under the
//! limits `|s'| <= min_i qd_max_i / |b_i - a_i|` and likewise for `s''`, `s'''`: every joint
//! stays inside its velocity, acceleration and jerk limits. The segments are concatenated (at
//! rest at each vertex), slowed down uniformly in time until the torques at the nodes are within
//! their limits (at most 12 tries, factor 1.2 each), and sampled at the N + 1 nodes; the jerk of
//! interval `k` is the mean `(qdd_{k+1} - qdd_k) / h`.

use super::transcription::{Problem, MAX_STATE};
use crate::dynamics;

/// A piecewise-constant-jerk profile: `(duration s, jerk)` phases from rest at 0.
#[derive(Clone, Debug, PartialEq)]
pub struct JerkProfile {
    /// Phases `(duration (s), jerk (units / s^3))`.
    pub phases: Vec<(f64, f64)>,
}

impl JerkProfile {
    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.phases.iter().map(|p| p.0).sum()
    }

    /// Position, velocity and acceleration at time `t` (clamped to the profile).
    pub fn eval(&self, t: f64) -> [f64; 3] {
        let (mut s, mut v, mut a) = (0.0, 0.0, 0.0);
        let mut rem = t.max(0.0);
        for &(d, j) in &self.phases {
            let dt = rem.min(d);
            s += v * dt + a * dt * dt / 2.0 + j * dt * dt * dt / 6.0;
            v += a * dt + j * dt * dt / 2.0;
            a += j * dt;
            rem -= dt;
            if rem <= 0.0 {
                break;
            }
        }
        [s, v, a]
    }
}

/// Time-optimal rest-to-rest profile over distance `dist >= 0` with velocity, acceleration and
/// jerk limits `v_max`, `a_max`, `j_max` (all positive). The peak velocity is found by bisection
/// on the distance of the accelerate-decelerate phases.
pub fn rest_to_rest(dist: f64, v_max: f64, a_max: f64, j_max: f64) -> JerkProfile {
    if dist <= 0.0 {
        return JerkProfile { phases: vec![] };
    }
    // times (tj, ta) to accelerate from 0 to v
    let phases_for = |v: f64| -> (f64, f64) {
        if v * j_max >= a_max * a_max {
            (a_max / j_max, v / a_max - a_max / j_max)
        } else {
            ((v / j_max).sqrt(), 0.0)
        }
    };
    let dist_for = |v: f64| {
        let (tj, ta) = phases_for(v);
        v * (2.0 * tj + ta)
    };
    let (vp, tv) = if dist_for(v_max) <= dist {
        (v_max, (dist - dist_for(v_max)) / v_max)
    } else {
        let (mut lo, mut hi) = (0.0, v_max);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if dist_for(mid) > dist {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        (0.5 * (lo + hi), 0.0)
    };
    let (tj, ta) = phases_for(vp);
    JerkProfile {
        phases: vec![(tj, j_max), (ta, 0.0), (tj, -j_max), (tv, 0.0), (tj, -j_max), (ta, 0.0), (tj, j_max)],
    }
}

/// One segment of the polyline with its profile.
struct Segment {
    a: Vec<f64>,
    dq: Vec<f64>,
    prof: JerkProfile,
}

/// The time-scaled polyline: configuration, velocity and acceleration at any time.
pub struct ScaledPath {
    segs: Vec<Segment>,
    /// Slow-down factor applied to time.
    pub slow: f64,
}

impl ScaledPath {
    /// Build from a polyline and the limits of `p`.
    pub fn new(p: &Problem, poly: &[Vec<f64>]) -> Self {
        let n = p.n;
        let mut segs = Vec::new();
        for w in poly.windows(2) {
            let dq: Vec<f64> = (0..n).map(|i| w[1][i] - w[0][i]).collect();
            let (mut v, mut a, mut j) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
            for i in 0..n {
                let d = dq[i].abs();
                if d > 1e-12 {
                    v = v.min(p.qd_max[i] / d);
                    a = a.min(p.qdd_max[i] / d);
                    j = j.min(p.jerk_max[i] / d);
                }
            }
            if v.is_finite() {
                segs.push(Segment { a: w[0].clone(), dq, prof: rest_to_rest(1.0, v, a, j) });
            }
        }
        ScaledPath { segs, slow: 1.0 }
    }

    /// Total duration (s), including the slow-down.
    pub fn duration(&self) -> f64 {
        self.slow * self.segs.iter().map(|s| s.prof.duration()).sum::<f64>()
    }

    /// State `[q, qd, qdd]` at time `t`.
    pub fn state(&self, n: usize, q0: &[f64], t: f64) -> [f64; MAX_STATE] {
        let mut x = [0.0; MAX_STATE];
        x[..n].copy_from_slice(&q0[..n]);
        let c = self.slow;
        let mut rem = t / c;
        for (k, s) in self.segs.iter().enumerate() {
            let d = s.prof.duration();
            if rem <= d || k + 1 == self.segs.len() {
                let [sv, sd, sa] = s.prof.eval(rem);
                for i in 0..n {
                    x[i] = s.a[i] + sv * s.dq[i];
                    x[n + i] = sd * s.dq[i] / c;
                    x[2 * n + i] = sa * s.dq[i] / (c * c);
                }
                return x;
            }
            rem -= d;
        }
        x
    }
}

/// Initial decision vector for `p` from `poly` (the aspect path; straight line = 2 points).
/// The first and last points are replaced by `q0`, `qT` if they differ. Returns `z` and sets
/// nothing else; `p.h_ref` should be set to `z[ih]` by the caller.
pub fn initial_guess(p: &Problem, poly: &[Vec<f64>]) -> Vec<f64> {
    let n = p.n;
    let mut pts: Vec<Vec<f64>> = Vec::with_capacity(poly.len() + 2);
    pts.push(p.q0[..n].to_vec());
    for q in poly {
        if q.len() == n && pts.last().map(|l| max_abs_diff(l, q) > 1e-12).unwrap_or(true) {
            pts.push(q.clone());
        }
    }
    if max_abs_diff(pts.last().unwrap(), &p.qt[..n]) > 1e-12 {
        pts.push(p.qt[..n].to_vec());
    }
    let mut path = ScaledPath::new(p, &pts);
    let nint = p.nint;
    let zero = vec![0.0; n];
    // slow down until the node torques are within limits
    for _ in 0..12 {
        let t_tot = path.duration().max(nint as f64 * p.h_min * 2.0);
        let h = t_tot / nint as f64;
        let mut worst: f64 = 0.0;
        for k in 0..=nint {
            let x = path.state(n, &p.q0, k as f64 * h);
            let tau = dynamics::inverse_dynamics(p.robot, &x[..n], &x[n..2 * n], &x[2 * n..3 * n]);
            for i in 0..n {
                worst = worst.max(tau[i].abs() / p.tau_max[i]);
            }
        }
        let _ = &zero;
        if worst <= 1.0 {
            break;
        }
        path.slow *= 1.2;
    }
    let t_tot = path.duration().max(nint as f64 * p.h_min * 2.0).min(nint as f64 * p.h_max);
    let h = t_tot / nint as f64;
    let mut z = vec![0.0; p.nv()];
    let mut xs = Vec::with_capacity(nint + 1);
    for k in 0..=nint {
        xs.push(path.state(n, &p.q0, k as f64 * h));
    }
    for (k, x) in xs.iter().enumerate() {
        if let Some(b) = p.ix(k) {
            z[b..b + 3 * n].copy_from_slice(&x[..3 * n]);
        }
    }
    for k in 0..nint {
        for i in 0..n {
            let u = (xs[k + 1][2 * n + i] - xs[k][2 * n + i]) / h;
            z[p.iu(k) + i] = u.clamp(-p.jerk_max[i], p.jerk_max[i]);
        }
    }
    for k in 0..nint {
        z[p.ih(k)] = h;
    }
    // clip into the simple bounds
    let (lo, hi) = p.var_bounds();
    for i in 0..z.len() {
        z[i] = z[i].clamp(lo[i], hi[i]);
    }
    z
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_reaches_the_distance_at_rest_within_limits() {
        for &(d, v, a, j) in &[
            (1.0, 2.0, 10.0, 100.0),
            (0.01, 2.0, 10.0, 100.0),
            (3.0, 2.0, 10.0, 100.0),
            (0.2, 0.5, 10.0, 100.0),
        ] {
            let p = rest_to_rest(d, v, a, j);
            let t = p.duration();
            let [s, sd, sa] = p.eval(t);
            assert!((s - d).abs() < 1e-9 * d.max(1.0), "{s} vs {d}");
            assert!(sd.abs() < 1e-9 && sa.abs() < 1e-7, "{sd} {sa}");
            for k in 0..=1000 {
                let [_, vv, aa] = p.eval(t * k as f64 / 1000.0);
                assert!(vv <= v * (1.0 + 1e-9) && aa.abs() <= a * (1.0 + 1e-9));
            }
        }
    }
}
