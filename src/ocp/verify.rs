//! Verification of a solved trajectory by dense exact re-integration.
//!
//! The piecewise-constant jerk is integrated exactly (cubic) from `x(0) = [q0, 0, 0]`, ignoring
//! the node states of the solver, at `substeps + 1` points of every interval. At each point
//! the joint, velocity, acceleration, jerk and torque limits and `s * det(D J(q)) >= eps` are
//! checked; the terminal state is compared with `[qT, 0, 0]`. The velocity (quadratic on each
//! interval) and the position (cubic) are in addition checked at their exact extrema inside
//! every interval, so their check does not depend on the density. The largest violation of
//! every family is reported in its own units and relative to its bound; [`Verification::worst`]
//! names the family with the largest relative excess.
//!
//! With the default settings ([`OcpSettings::verify_substeps`] = 40,
//! [`OcpSettings::verify_tol_rel`] = [`OcpSettings::verify_tol_eps`] = 1e-6,
//! [`OcpSettings::verify_tol_q`] = 1e-6 rad) a passed verification means: at every sample,
//! `|qd_i| <= (1 + 1e-6) qd_max_i` (also at the exact extrema), `|qdd_i|`, `|jerk_i|`,
//! `|tau_i|` within `(1 + 1e-6)` times their limits, `q` within its limits to 1e-6 rad (also at
//! the exact extrema) and `s det(D J) >= (1 - 1e-6) eps`.

use super::settings::OcpSettings;
use super::transcription::{propagate, Problem, State, MAX_STATE};
use crate::dynamics;
use crate::kinematics;
use serde::Serialize;

/// A trajectory with piecewise-constant jerk on N intervals of length `h`.
#[derive(Clone, Debug, Serialize)]
pub struct Trajectory {
    /// Number of joints.
    pub n: usize,
    /// Interval length (s).
    pub h: f64,
    /// Node states `[q, qd, qdd]` as solved (N + 1 entries, `3n` values each).
    pub nodes: Vec<Vec<f64>>,
    /// Jerk per interval (N entries, `n` values each, rad/s^3).
    pub jerk: Vec<Vec<f64>>,
    /// Start configuration (rad).
    pub q0: Vec<f64>,
}

/// One sample of the re-integrated trajectory.
#[derive(Clone, Debug, Serialize)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Whether the sample is a node (`t = k h`).
    pub node: bool,
    /// Interval index.
    pub interval: usize,
    /// Configuration (rad).
    pub q: Vec<f64>,
    /// Velocity (rad/s).
    pub qd: Vec<f64>,
    /// Acceleration (rad/s^2).
    pub qdd: Vec<f64>,
    /// Jerk (rad/s^3), the value of the interval (for the last node, of the last interval).
    pub jerk: Vec<f64>,
    /// Inverse-dynamics torque (N m).
    pub tau: Vec<f64>,
    /// `det(D J(q))`.
    pub det: f64,
}

impl Trajectory {
    /// Build from a solver vector of `p`.
    pub fn from_z(p: &Problem, z: &[f64]) -> Self {
        let n = p.n;
        let h = p.h(z);
        let nodes = (0..=p.nint).map(|k| p.state(z, k)[..3 * n].to_vec()).collect();
        let jerk = (0..p.nint).map(|k| p.input(z, k).to_vec()).collect();
        Trajectory { n, h, nodes, jerk, q0: p.q0[..n].to_vec() }
    }

    /// Duration `T = N h` (s).
    pub fn duration(&self) -> f64 {
        self.h * self.jerk.len() as f64
    }

    /// Re-integrate exactly from `[q0, 0, 0]` with `substeps` samples per interval (nodes
    /// included once), computing torques and `det(D J)`.
    pub fn resample(&self, robot: &crate::robot::Robot, substeps: usize) -> Vec<Sample> {
        let n = self.n;
        let mut out = Vec::with_capacity(self.jerk.len() * substeps + 1);
        let mut x: State = [0.0; MAX_STATE];
        x[..n].copy_from_slice(&self.q0);
        let nint = self.jerk.len();
        for k in 0..nint {
            let u = &self.jerk[k];
            for sidx in 0..substeps {
                let t = self.h * sidx as f64 / substeps as f64;
                let xs = propagate(n, &x, u, t);
                out.push(self.sample(robot, k as f64 * self.h + t, sidx == 0, k, &xs, u));
            }
            x = propagate(n, &x, u, self.h);
        }
        let last = &self.jerk[nint - 1];
        out.push(self.sample(robot, nint as f64 * self.h, true, nint, &x, last));
        out
    }

    fn sample(
        &self,
        robot: &crate::robot::Robot,
        t: f64,
        node: bool,
        k: usize,
        x: &State,
        u: &[f64],
    ) -> Sample {
        let n = self.n;
        let tau = dynamics::inverse_dynamics(robot, &x[..n], &x[n..2 * n], &x[2 * n..3 * n]);
        Sample {
            t,
            node,
            interval: k,
            q: x[..n].to_vec(),
            qd: x[n..2 * n].to_vec(),
            qdd: x[2 * n..3 * n].to_vec(),
            jerk: u.to_vec(),
            tau: tau[..n].to_vec(),
            det: kinematics::scaled_det(robot, &x[..n]),
        }
    }
}

/// Largest violation of each constraint family (own units: rad, rad/s, rad/s^2, rad/s^3, N m,
/// det(D J) units below `eps`; terminal: max abs state error), and the verdict.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Verification {
    /// All checks within tolerance.
    pub passed: bool,
    /// Joint position limits (rad).
    pub q: f64,
    /// Velocity limits (rad/s).
    pub qd: f64,
    /// The largest velocity excess relative to its limit, `max(|qd_i| / qd_max_i) - 1`
    /// clipped at 0 (dimensionless).
    pub qd_rel: f64,
    /// Acceleration limits (rad/s^2).
    pub qdd: f64,
    /// The largest acceleration excess relative to its limit (dimensionless).
    pub qdd_rel: f64,
    /// Jerk limits (rad/s^3).
    pub jerk: f64,
    /// Torque limits (N m).
    pub torque: f64,
    /// The largest torque excess relative to its limit, `max(|tau_i| / tau_max_i) - 1`
    /// clipped at 0 (dimensionless).
    pub torque_rel: f64,
    /// `max(0, eps - s det(D J))` over the samples.
    pub singularity: f64,
    /// Terminal state error of the re-integration (max over components).
    pub terminal: f64,
    /// Smallest `mu = |det(D J)|` over the samples.
    pub min_mu: f64,
    /// Smallest `s det(D J)` over the samples.
    pub min_signed_det: f64,
    /// `det(D J)` kept the sign of the start at every sample.
    pub sign_kept: bool,
    /// Samples per interval used.
    pub substeps: usize,
    /// The families that failed.
    pub failed: Vec<String>,
    /// The failed family with the largest excess relative to its bound (`q`: rad over the
    /// limit; `singularity`: `1 - min s det(D J) / eps`; `terminal`: the state error), if any.
    pub worst: Option<String>,
    /// That relative excess (0 when passed).
    pub worst_rel: f64,
}

/// Verify `traj` against the limits of `p` (see the module docs).
pub fn verify(p: &Problem, traj: &Trajectory, s: &OcpSettings) -> Verification {
    let n = p.n;
    let samples = traj.resample(p.robot, s.verify_substeps.max(20));
    let mut v = Verification {
        passed: true,
        q: 0.0,
        qd: 0.0,
        qd_rel: 0.0,
        qdd: 0.0,
        qdd_rel: 0.0,
        jerk: 0.0,
        torque: 0.0,
        torque_rel: 0.0,
        singularity: 0.0,
        terminal: 0.0,
        min_mu: f64::INFINITY,
        min_signed_det: f64::INFINITY,
        sign_kept: true,
        substeps: s.verify_substeps.max(20),
        failed: Vec::new(),
        worst: None,
        worst_rel: 0.0,
    };
    let (mut rq, mut rqd, mut rqdd, mut rj, mut rt) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for sm in &samples {
        for i in 0..n {
            let vq = (p.q_lo[i] - sm.q[i]).max(sm.q[i] - p.q_hi[i]).max(0.0);
            v.q = v.q.max(vq);
            let e = (sm.qd[i].abs() - p.qd_max[i]).max(0.0);
            v.qd = v.qd.max(e);
            rqd = rqd.max(e / p.qd_max[i]);
            let e = (sm.qdd[i].abs() - p.qdd_max[i]).max(0.0);
            v.qdd = v.qdd.max(e);
            rqdd = rqdd.max(e / p.qdd_max[i]);
            let e = (sm.jerk[i].abs() - p.jerk_max[i]).max(0.0);
            v.jerk = v.jerk.max(e);
            rj = rj.max(e / p.jerk_max[i]);
            let e = (sm.tau[i].abs() - p.tau_max[i]).max(0.0);
            v.torque = v.torque.max(e);
            rt = rt.max(e / p.tau_max[i]);
        }
        if sm.node && sm.interval < traj.jerk.len() {
            // exact extrema of the quadratic velocity and the cubic position inside the interval
            let h = traj.h;
            for i in 0..n {
                let (q, qd, a, u) = (sm.q[i], sm.qd[i], sm.qdd[i], sm.jerk[i]);
                let at = |t: f64| {
                    (q + qd * t + a * t * t / 2.0 + u * t * t * t / 6.0, qd + a * t + u * t * t / 2.0)
                };
                if u != 0.0 {
                    let ts = -a / u;
                    if ts > 0.0 && ts < h {
                        let e = (at(ts).1.abs() - p.qd_max[i]).max(0.0);
                        v.qd = v.qd.max(e);
                        rqd = rqd.max(e / p.qd_max[i]);
                    }
                }
                // roots of qd(t) = qd + a t + u t^2 / 2 in (0, h)
                let mut roots = [f64::NAN; 2];
                if u.abs() > 1e-300 {
                    let disc = a * a - 2.0 * u * qd;
                    if disc >= 0.0 {
                        let sq = disc.sqrt();
                        roots = [(-a + sq) / u, (-a - sq) / u];
                    }
                } else if a != 0.0 {
                    roots[0] = -qd / a;
                }
                for t in roots {
                    if t > 0.0 && t < h {
                        let qt = at(t).0;
                        v.q = v.q.max((p.q_lo[i] - qt).max(qt - p.q_hi[i]).max(0.0));
                    }
                }
            }
        }
        rq = rq.max(v.q);
        let sd = p.sign * sm.det;
        v.min_signed_det = v.min_signed_det.min(sd);
        v.min_mu = v.min_mu.min(sm.det.abs());
        if sd <= 0.0 {
            v.sign_kept = false;
        }
        v.singularity = v.singularity.max(p.eps - sd);
    }
    v.singularity = v.singularity.max(0.0);
    let last = samples.last().unwrap();
    let mut term = 0.0f64;
    for i in 0..n {
        term = term.max((last.q[i] - p.qt[i]).abs()).max(last.qd[i].abs()).max(last.qdd[i].abs());
    }
    v.terminal = term;
    v.qd_rel = rqd;
    v.qdd_rel = rqdd;
    v.torque_rel = rt;
    let tol = s.verify_tol_rel;
    let sing_bad = !v.sign_kept || v.min_signed_det < (1.0 - s.verify_tol_eps) * p.eps;
    let sing_rel = if p.eps > 0.0 { (1.0 - v.min_signed_det / p.eps).max(0.0) } else { 0.0 };
    let sing_rel = if v.sign_kept { sing_rel } else { sing_rel.max(1.0) };
    let mut worst: (Option<String>, f64) = (None, 0.0);
    let mut fail = |name: &str, bad: bool, rel: f64| {
        if bad {
            v.failed.push(name.to_string());
            if worst.0.is_none() || rel > worst.1 {
                worst = (Some(name.to_string()), rel);
            }
        }
    };
    fail("q", rq > s.verify_tol_q, rq);
    fail("qd", rqd > tol, rqd);
    fail("qdd", rqdd > tol, rqdd);
    fail("jerk", rj > tol, rj);
    fail("torque", rt > tol, rt);
    fail("terminal", term > s.verify_tol_terminal, term);
    fail("singularity", sing_bad, sing_rel);
    (v.worst, v.worst_rel) = worst;
    v.passed = v.failed.is_empty();
    v
}

/// The trajectory CSV (`trajectory.csv` of `plan --out`) of `samples` of a trajectory of
/// `robot`: a header `t, node, q_i..., qd_i..., qdd_i..., jerk_i..., tau_i..., det` (joints
/// numbered from 1), then one line per sample: `t` in s with 9 decimals, `node` 0 or 1, the
/// joint values (rad, rad/s, rad/s^2, rad/s^3, N m) and `det(D J)` with 9 significant digits.
pub fn to_csv(robot: &crate::robot::Robot, samples: &[Sample]) -> String {
    let n = robot.dof();
    let mut out = String::from("t,node");
    for pre in ["q", "qd", "qdd", "jerk", "tau"] {
        for i in 1..=n {
            out.push_str(&format!(",{pre}{i}"));
        }
    }
    out.push_str(",det\n");
    for sm in samples {
        out.push_str(&format!("{:.9},{}", sm.t, u8::from(sm.node)));
        for v in [&sm.q, &sm.qd, &sm.qdd, &sm.jerk, &sm.tau] {
            for x in v.iter() {
                out.push_str(&format!(",{x:.9e}"));
            }
        }
        out.push_str(&format!(",{:.9e}\n", sm.det));
    }
    out
}

/// The times (s) and configurations (rad) of a trajectory CSV of `robot` in `file` (as
/// [`to_csv`] writes it: the columns `t` and `q1..qn` are found by name, the others ignored).
/// At least two samples; every value a finite number. The error names the file, and the
/// missing column or the line and column of a bad value.
pub fn read_csv(
    robot: &crate::robot::Robot,
    file: &std::path::Path,
) -> Result<Vec<(f64, Vec<f64>)>, crate::files::FileError> {
    let name = file.display().to_string();
    let text = std::fs::read_to_string(file)
        .map_err(|cause| crate::files::FileError::Read { file: name.clone(), cause })?;
    parse_csv(robot, &name, &text)
}

/// [`read_csv`] of the text `text` of file `file`.
fn parse_csv(
    robot: &crate::robot::Robot,
    file: &str,
    text: &str,
) -> Result<Vec<(f64, Vec<f64>)>, crate::files::FileError> {
    let bad = |message: String| crate::files::FileError::Parse { file: file.to_string(), message };
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        head.iter().position(|h| h.trim() == name).ok_or_else(|| bad(format!("no column `{name}`")))
    };
    let it = col("t")?;
    let iq: Vec<usize> = (1..=robot.dof()).map(|i| col(&format!("q{i}"))).collect::<Result<_, _>>()?;
    let mut out = Vec::new();
    for (k, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<&str> = line.split(',').collect();
        let num = |i: usize| {
            v.get(i)
                .and_then(|x| x.trim().parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("line {}: column {} is not a finite number", k + 2, i + 1)))
        };
        out.push((num(it)?, iq.iter().map(|&i| num(i)).collect::<Result<Vec<f64>, _>>()?));
    }
    if out.len() < 2 {
        return Err(bad("fewer than two samples".into()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CSV written by `to_csv` reads back (times and configurations to the printed
    /// digits), and a broken file is a typed error naming the column or the line.
    #[test]
    fn trajectory_csv_round_trips_and_bad_files_are_typed_errors() {
        let robot = crate::robot::bundled("nonorth3r").unwrap();
        let s = |t: f64, q: Vec<f64>| Sample {
            t,
            node: true,
            interval: 0,
            qd: vec![0.0; 3],
            qdd: vec![0.0; 3],
            jerk: vec![0.0; 3],
            tau: vec![0.0; 3],
            det: 0.5,
            q,
        };
        let samples = vec![s(0.0, vec![0.1, -0.2, 0.3]), s(0.25, vec![1.0, 2.0, -3.0])];
        let text = to_csv(&robot, &samples);
        assert!(text.starts_with("t,node,q1,q2,q3,qd1,"), "{text}");
        let back = parse_csv(&robot, "x.csv", &text).unwrap();
        assert_eq!(back.len(), 2);
        for ((t, q), sm) in back.iter().zip(&samples) {
            assert!((t - sm.t).abs() < 1e-9);
            assert!(q.iter().zip(&sm.q).all(|(a, b)| (a - b).abs() < 1e-8), "{q:?}");
        }
        let err = |text: &str| parse_csv(&robot, "x.csv", text).unwrap_err().to_string();
        assert!(err("t,q1,q2\n0,1,2\n1,1,2\n").contains("no column `q3`"));
        assert!(err("t,q1,q2,q3\n0,1,2,3\n1,1,nan,3\n").contains("line 3: column 3"));
        assert!(err("t,q1,q2,q3\n0,1,2,3\n").contains("fewer than two samples"));
        assert!(err("").contains("no column `t`"));
        let missing = read_csv(&robot, std::path::Path::new("/nonexistent/trajectory.csv")).unwrap_err();
        assert!(matches!(missing, crate::files::FileError::Read { .. }), "{missing}");
    }
}
