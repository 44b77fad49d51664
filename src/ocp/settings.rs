//! Settings of the time-optimal OCP: transcription, SQP solver and verification.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a settings value was rejected.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum SettingsError {
    /// A field is out of its admissible range.
    #[error("OCP settings: `{field}` = {value}: {reason}")]
    Invalid {
        /// Field name as in the TOML file.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// A size is above its limit (a memory and time guard, checked before anything is built).
    #[error("OCP settings: `{field}` = {value} is above its limit {max} ({estimate}); lower it{flag}")]
    TooLarge {
        /// Field name as in the TOML file.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// The limit.
        max: f64,
        /// What the value would cost.
        estimate: String,
        /// The CLI flag, e.g. ` (CLI --nodes)`, or empty.
        flag: &'static str,
    },
    /// The TOML text does not parse or has unknown keys.
    #[error("OCP settings: {0}")]
    Parse(String),
}

/// Largest [`OcpSettings::nodes`]: the QP has about `4 n N` variables and `200 n N` Jacobian
/// entries (N = 2000, 6 joints: 48 000 variables, about 30 MB of QP data with the factorisation),
/// while the paper's examples use N = 50.
pub const MAX_NODES: usize = 2000;

/// Largest number of verification samples `nodes * verify_substeps` (each keeps `q, qd, qdd,
/// jerk, tau`: about [`SAMPLE_BYTES`] bytes; 10^6 samples are about 0.3 GB).
pub const MAX_VERIFY_SAMPLES: usize = 1_000_000;

/// Approximate memory of one verification sample of a 6R (bytes).
pub const SAMPLE_BYTES: usize = 300;

/// All settings of one OCP solve (paper eq. 7), with documented defaults.
///
/// Load from TOML with [`OcpSettings::from_toml`]; every field is optional and unknown keys are
/// rejected.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct OcpSettings {
    // --- transcription ---
    /// Number of shooting intervals N (the jerk is constant on each). Default 50; at most
    /// [`MAX_NODES`].
    pub nodes: usize,
    /// Jerk regularisation weight `k_j` (s^5 / rad^2) in `T + k_j * h * sum_k |u_k|^2`.
    /// Default 1e-6: with 3 joints at a jerk of 100 rad/s^3 the term is 3 % of `T`, small enough
    /// that `T` stays within a few per cent of the pure time optimum, large enough to make the
    /// bang-bang jerk unique.
    pub k_jerk: f64,
    /// Singularity threshold `eps` in `s * det(D J(q)) >= eps` (dimensionless for pose tasks,
    /// m^3 for 3R position tasks). Default 1e-3 (the paper's value).
    pub eps: f64,
    /// Number of interior points per interval at which the singularity constraint is also
    /// imposed (at `t_k + j h / (m + 1)`, `j = 1..m`, on the exact cubic). 0 gives the paper's
    /// node-only transcription, which can tunnel through thin singular regions. Default 3.
    pub interior_points: usize,
    /// Lower bound on the interval length h = T / N (s). Default 1e-4.
    pub h_min: f64,
    /// Upper bound on the interval length h (s). Default 1.0 (T <= N s).
    pub h_max: f64,
    /// Smallest admitted signed distance of every collision pair (m) at the nodes (and with
    /// `collision_interior` the interior points); used only when the OCP is given a collision
    /// model. The bound used is `max(collision_d_min, scene margin + 1e-3)`, so that the
    /// constrained points are strictly free. Default 0.01 (1 cm: room for the chord between the
    /// constrained points, which the verification checks at every substep).
    pub collision_d_min: f64,
    /// Pairs closer than this distance (m) at a point enter the QP linearised; farther pairs
    /// have constant rows. Must exceed the bound above. Default 0.1 (a trust-region step of the
    /// 3R examples moves a link point by a few cm).
    pub collision_activation: f64,
    /// Also impose the collision rows at the `interior_points` of every interval. Default true.
    pub collision_interior: bool,
    /// Conservative motion bound in the collision rows: each constrained point must clear
    /// `d_min` plus the largest distance change over the half-gap to its neighbours,
    /// `h sum_j c_pj qd_max_j / (2 (m + 1))` (see [`super::transcription::CollisionRows`]),
    /// so a trajectory that satisfies the rows (and its velocity limits) cannot pass through
    /// an obstacle between two constrained points. Default true; `false` gives the plain
    /// point-wise rows.
    pub collision_motion_bound: bool,
    /// Leave out of the SQP the pairs that stay far from each other along the initial guess:
    /// farther than `collision_activation` plus twice the guess's motion bound plus
    /// `collision_prune_reserve` times the pair's lever arms. Exact, not a heuristic: after the
    /// solve every pruned pair must be inactive (effective clearance above the activation
    /// distance) at every constrained point of the solution, where its rows would have been
    /// constant; otherwise the OCP is solved again with every pair. Default true.
    pub collision_prune: bool,
    /// Joint motion (rad) the pruning allows the solution to make away from the guess before a
    /// pair must be kept. Default 0.05.
    pub collision_prune_reserve: f64,
    // --- SQP ---
    /// Feasibility tolerance: largest scaled constraint violation accepted at `optimal`
    /// (dynamics rows in rad, rad/s / qd_max, rad/s^2 / qdd_max; torques / tau_max;
    /// singularity in units of det(D J)). Default 1e-7.
    pub tol_feas: f64,
    /// Optimality tolerance: the predicted decrease of the l1 merit model of the last QP step,
    /// relative to `max(1, |objective|)`. Default 1e-7 (0.1 microsecond on a 1 s motion).
    pub tol_opt: f64,
    /// Step tolerance: a feasible iterate whose QP step is below this (scaled infinity norm,
    /// trust region inactive) is accepted as optimal. Default 1e-9.
    pub tol_step: f64,
    /// KKT tolerance of the accepted-step test: an accepted step (trust region inactive) whose
    /// end point is feasible (`tol_feas`) and whose Lagrangian gradient (objective gradient
    /// plus the constraint Jacobian times the step QP's multipliers, scaled variables) and
    /// complementarity products are below `tol_kkt * max(1, |objective|)` ends the SQP as
    /// `optimal` without the confirming QP; 0 disables the test. Default 1e-6 (the iterate at
    /// which `tol_opt` would stop one QP later on the 3R bench pairs; 1e-5 stops one QP
    /// earlier still, at a T* differing by ~1.6e-7 relative).
    pub tol_kkt: f64,
    /// Maximum number of SQP iterations (QP solves, including rejected steps). Default 300.
    pub max_iter: usize,
    /// Initial trust-region radius (scaled infinity norm: q in rad, qd / qd_max, qdd / qdd_max,
    /// u / jerk_max, h / h_0). Default 0.05 (larger first steps are mostly rejected on the 3R
    /// pairs: 46 QPs at 0.5 against 23 at 0.05 on the nonorth3r bench pair at N = 50).
    pub tr_init: f64,
    /// Trust-region weight of the rates (qd, qdd, u) relative to their scales: their radius is
    /// `tr_rate_weight * Delta * scale` (they enter the constraints nearly linearly, so the
    /// region may be wider for them). Default 2 (3 before the projection correction and the
    /// slack-free QPs; with them, 2 saves 10-30 % of the IPM iterations on the 3R bench pairs and
    /// plan jobs).
    pub tr_rate_weight: f64,
    /// Factor by which the trust region grows after a very successful step that reached it.
    /// Default 2.
    pub tr_grow: f64,
    /// Largest trust-region radius. Default 10.
    pub tr_max: f64,
    /// Smallest trust-region radius; below it the solve stops (`infeasible` when the iterate
    /// violates constraints, else `numerical_error`). Default 1e-10.
    pub tr_min: f64,
    /// Step acceptance threshold on actual / predicted merit decrease. Default 1e-4.
    pub tr_eta: f64,
    /// Initial l1 penalty weight `rho` on the elastic slacks. Default 10.
    pub rho_init: f64,
    /// Largest penalty weight; a local minimiser of the violation at this weight is reported
    /// `infeasible`. Default 1e8.
    pub rho_max: f64,
    /// Diagonal damping added to the Hessian (in scaled variables). Default 1e-6.
    pub hess_damping: f64,
    /// Include the curvature of `det(D J)` (finite differences of its analytic gradient) in the
    /// Hessian, block-wise projected onto the PSD cone together with the exact objective and
    /// dynamics curvature. Default true.
    pub sing_curvature: bool,
    /// Try one second-order correction when a step is rejected (against the Maratos effect).
    /// Default true.
    pub second_order_correction: bool,
    /// Before the second-order-correction QP of a rejected step, try a QP-free correction: the
    /// minimum-norm projection (scaled variables, `h` fixed) of the trial point back onto the
    /// dynamics rows and the inequality rows active in the QP step or violated, with the
    /// current Jacobian (one sparse LDL). Default true (on the nonorth3r bench pair at N = 50:
    /// 21 instead of 27 QPs at `qp_tol = 1e-8`, 14 at `qp_tol = 1e-10`).
    pub soc_projection: bool,
    /// Newton steps of that projection (each re-evaluates the constraints). Default 3.
    pub soc_projection_steps: usize,
    /// Maximum interior-point iterations of each clarabel QP. Default 200.
    pub qp_max_iter: u32,
    /// Tolerance of each clarabel QP (its duality-gap and feasibility tolerances). Default
    /// 1e-10: with 1e-8 the QP objective (hence the predicted decrease) is only accurate to
    /// about `1e-8 * rho`, the steps wander in the nearly flat jerk directions near the
    /// optimum and the SQP needs 5-10 more QPs to meet `tol_opt` (nonorth3r bench pair at
    /// N = 50: 21 QPs / 390 IPM iterations at 1e-8, 14 / 291 at 1e-10).
    pub qp_tol: f64,
    /// Loosen the QP tolerance while far from convergence: `1e-2` times the larger of the last
    /// predicted relative merit decrease and the violation, within `[qp_tol, 1e-5]`, never
    /// increasing. Default false.
    pub qp_tol_adaptive: bool,
    /// Maximum iterative-refinement steps of clarabel's KKT solves in the slack-free QPs (the
    /// elastic layouts, badly scaled by penalty weights up to `rho_max`, use at least 2 steps
    /// and a regularisation of at least 1e-8; with 0 there, the thin-plate OCP of
    /// tests/collision.rs ended `max_iter` instead of `infeasible`). Default 0: with
    /// `qp_static_reg = 1e-10` the regularised factorisation is accurate enough, and the
    /// refinement's extra solves and residual products were 25-30 % of the QP time (callgrind
    /// instruction counts on the 3R and CRX bench pairs: 9-34 % fewer with 0 than with 2, the
    /// same SQP iterations; see results/casadi_crosscheck/README.md).
    pub qp_refine_max_iter: u32,
    /// Static regularisation of clarabel's KKT factorisation (its
    /// `static_regularization_constant`). Default 1e-10 (clarabel's 1e-8 costs 3-20 % more IPM
    /// iterations without refinement; 1e-6 is 8x slower, 1e-12 needs more iterations).
    pub qp_static_reg: f64,
    /// Solve each QP first with the linearised dynamics as hard equalities (no elastic slacks,
    /// a KKT system about a third smaller); once such a QP fails (infeasible linearisation),
    /// the elastic QP is used for the rest of the solve. Default true.
    pub qp_hard_dynamics: bool,
    /// With `qp_hard_dynamics`, first solve each QP with the torque, singularity and collision
    /// rows hard too (no elastic slacks at all: on the nonorth3r bench pair at N = 50, 641
    /// instead of 987 QP variables); once such a QP fails, the layout with slacks on those rows
    /// is used from then on. Default true (with the projection correction: 195-241 instead of
    /// 212-259 IPM iterations on the 3R bench pairs at N = 50, 224 instead of 350 at N = 100).
    pub qp_hard_inequalities: bool,
    /// Nonmonotone trust region: a step is accepted when it decreases the largest merit value
    /// of the last `nonmonotone` accepted iterates (plus the current one) by `tr_eta` times the
    /// predicted decrease; 0 gives the classical monotone test. Default 5 (halves the QP count
    /// on the 3R bench pairs: the l1 merit rejects many good steps near feasibility).
    pub nonmonotone: usize,
    /// The trust region grows (`tr_grow`) after a successful boundary step only if the new
    /// iterate's largest violation is at most this factor times the old one's (at least
    /// `tol_feas`): a step that a correction saved but that left a much larger violation is
    /// not followed by a larger one. Default 1000 (nonorth3r bench pair N = 50: 225 -> 167 IPM
    /// iterations, other bench pairs unchanged; 3-100 cost the PtP winner pair 17-32 IPM
    /// iterations, 1e4 loses the gain). `inf` disables the condition.
    pub tr_grow_viol_ratio: f64,
    /// Print one line per SQP iteration to stderr. Default false.
    pub verbose: bool,
    // --- verification ---
    /// Substeps per interval of the dense re-integration (at least 20). Default 40: every
    /// interval is sampled at 40 equally spaced points (nodes included), and the velocity and
    /// position also at their exact extrema inside each interval; at most
    /// [`MAX_VERIFY_SAMPLES`] samples in all (`nodes * verify_substeps`).
    pub verify_substeps: usize,
    /// Back-off tightening rounds after an `optimal` SQP whose verification fails only between
    /// the nodes (the position, velocity, acceleration and torque limits, which the
    /// transcription imposes at the nodes, and / or `s det(D J) >= eps`, imposed at the nodes
    /// and `interior_points` per interval). Each round starts warm from the last solution,
    /// tightens the node bounds by the measured excess plus a margin of 1e-4 relative (node
    /// velocity, acceleration and torque bounds scaled by `(1 - 1e-4) / (1 + excess)`, node
    /// position bounds moved in by `1.1 x` the excess (rad) plus 1e-6 rad, the node and interior
    /// singularity bound raised to `eps + deficit (1 + 1e-4) + 1e-4 eps`; a sign change between
    /// the nodes doubles the interior points, at most 16, and is not retried with
    /// `interior_points = 0`, the paper's node-only transcription), re-solves, and verifies
    /// against the original limits; rounds repeat until the verification passes or the budget
    /// is spent. A re-solve that does not end optimal stops the rounds (the result stays
    /// `verification_failed`). The result reports `T_transcription` (the untightened
    /// problem's optimum), `T` (the verified trajectory) and `tightening_rounds`. Default 8
    /// (at most 20); 0 reports such a result `verification_failed` at once.
    pub verify_retries: usize,
    /// Relative tolerance of the verification on the qd, qdd, jerk and torque limits (a
    /// fraction of each limit). Default 1e-6 (reached by the back-off rounds of
    /// `verify_retries`: node-only bounds let the exact cubic overshoot the velocity bound
    /// between nodes by about `jerk_max h^2 / 8`).
    pub verify_tol_rel: f64,
    /// Absolute tolerance of the verification on the joint position limits (rad). Default 1e-6.
    pub verify_tol_q: f64,
    /// The verification accepts `s * det(D J) >= (1 - verify_tol_eps) * eps` at the samples
    /// (the sign must be kept strictly). Default 1e-6.
    pub verify_tol_eps: f64,
    /// Absolute tolerance on the terminal state of the re-integration (rad, rad/s, rad/s^2).
    /// Default 1e-5.
    pub verify_tol_terminal: f64,
}

impl Default for OcpSettings {
    fn default() -> Self {
        OcpSettings {
            nodes: 50,
            k_jerk: 1e-6,
            eps: 1e-3,
            interior_points: 3,
            h_min: 1e-4,
            h_max: 1.0,
            collision_d_min: 0.01,
            collision_activation: 0.1,
            collision_interior: true,
            collision_motion_bound: true,
            collision_prune: true,
            collision_prune_reserve: 0.05,
            tol_feas: 1e-7,
            tol_opt: 1e-7,
            tol_step: 1e-9,
            tol_kkt: 1e-6,
            max_iter: 300,
            tr_init: 0.05,
            tr_rate_weight: 2.0,
            tr_grow: 2.0,
            tr_max: 10.0,
            tr_min: 1e-10,
            tr_eta: 1e-4,
            rho_init: 10.0,
            rho_max: 1e8,
            hess_damping: 1e-6,
            sing_curvature: true,
            second_order_correction: true,
            soc_projection: true,
            soc_projection_steps: 3,
            qp_max_iter: 200,
            qp_tol: 1e-10,
            qp_tol_adaptive: false,
            qp_refine_max_iter: 0,
            qp_static_reg: 1e-10,
            qp_hard_dynamics: true,
            qp_hard_inequalities: true,
            nonmonotone: 5,
            tr_grow_viol_ratio: 1000.0,
            verbose: false,
            verify_substeps: 40,
            verify_retries: 8,
            verify_tol_rel: 1e-6,
            verify_tol_q: 1e-6,
            verify_tol_eps: 1e-6,
            verify_tol_terminal: 1e-5,
        }
    }
}

impl OcpSettings {
    /// Parse settings from TOML text (every key optional) and validate them.
    pub fn from_toml(text: &str) -> Result<Self, SettingsError> {
        let s: OcpSettings = toml::from_str(text).map_err(|e| SettingsError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Check every field's range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        fn bad(field: &'static str, value: f64, reason: &'static str) -> Result<(), SettingsError> {
            Err(SettingsError::Invalid { field, value, reason })
        }
        let pos = |f: &'static str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                bad(f, v, "must be positive and finite")
            }
        };
        if self.nodes < 2 {
            return bad("nodes", self.nodes as f64, "must be at least 2");
        }
        if self.nodes > MAX_NODES {
            return Err(SettingsError::TooLarge {
                field: "nodes",
                value: self.nodes as f64,
                max: MAX_NODES as f64,
                estimate: format!(
                    "{} QP variables for a 6R, the paper uses 50",
                    4 * 6 * self.nodes as u128 + 1
                ),
                flag: " (CLI --nodes)",
            });
        }
        if !(self.k_jerk >= 0.0 && self.k_jerk.is_finite()) {
            return bad("k_jerk", self.k_jerk, "must be >= 0 and finite");
        }
        if !(self.eps >= 0.0 && self.eps.is_finite()) {
            return bad("eps", self.eps, "must be >= 0 and finite");
        }
        if self.interior_points > 50 {
            return bad("interior_points", self.interior_points as f64, "at most 50");
        }
        pos("h_min", self.h_min)?;
        pos("h_max", self.h_max)?;
        if self.h_max <= self.h_min {
            return bad("h_max", self.h_max, "must exceed h_min");
        }
        if !(self.collision_d_min >= 0.0 && self.collision_d_min.is_finite()) {
            return bad("collision_d_min", self.collision_d_min, "must be >= 0 and finite");
        }
        if !(self.collision_prune_reserve >= 0.0 && self.collision_prune_reserve.is_finite()) {
            return bad("collision_prune_reserve", self.collision_prune_reserve, "must be >= 0 and finite");
        }
        if !(self.collision_activation > self.collision_d_min && self.collision_activation.is_finite()) {
            return bad(
                "collision_activation",
                self.collision_activation,
                "must exceed collision_d_min and be finite",
            );
        }
        pos("tol_feas", self.tol_feas)?;
        pos("tol_opt", self.tol_opt)?;
        pos("tol_step", self.tol_step)?;
        if !(self.tr_grow_viol_ratio >= 1.0) {
            return bad("tr_grow_viol_ratio", self.tr_grow_viol_ratio, "must be >= 1");
        }
        if !(self.tol_kkt >= 0.0 && self.tol_kkt.is_finite()) {
            return bad("tol_kkt", self.tol_kkt, "must be >= 0 and finite");
        }
        if self.max_iter == 0 {
            return bad("max_iter", 0.0, "must be at least 1");
        }
        pos("tr_init", self.tr_init)?;
        pos("tr_max", self.tr_max)?;
        if !(self.tr_grow >= 1.0 && self.tr_grow.is_finite()) {
            return bad("tr_grow", self.tr_grow, "must be >= 1 and finite");
        }
        pos("tr_rate_weight", self.tr_rate_weight)?;
        pos("tr_min", self.tr_min)?;
        if !(self.tr_eta > 0.0 && self.tr_eta < 0.25) {
            return bad("tr_eta", self.tr_eta, "must lie in (0, 0.25)");
        }
        pos("rho_init", self.rho_init)?;
        pos("rho_max", self.rho_max)?;
        if !(self.hess_damping >= 0.0 && self.hess_damping.is_finite()) {
            return bad("hess_damping", self.hess_damping, "must be >= 0 and finite");
        }
        pos("qp_tol", self.qp_tol)?;
        if !(self.qp_static_reg > 0.0 && self.qp_static_reg < 1e-3) {
            return bad("qp_static_reg", self.qp_static_reg, "must lie in (0, 1e-3)");
        }
        if self.soc_projection_steps > 10 {
            return bad("soc_projection_steps", self.soc_projection_steps as f64, "at most 10");
        }
        if self.nonmonotone > 50 {
            return bad("nonmonotone", self.nonmonotone as f64, "at most 50");
        }
        if self.qp_max_iter == 0 {
            return bad("qp_max_iter", 0.0, "must be at least 1");
        }
        if self.verify_retries > 20 {
            return bad("verify_retries", self.verify_retries as f64, "at most 20");
        }
        if self.verify_substeps < 20 {
            return bad("verify_substeps", self.verify_substeps as f64, "must be at least 20");
        }
        let samples = self.nodes as u128 * self.verify_substeps as u128;
        if samples > MAX_VERIFY_SAMPLES as u128 {
            return Err(SettingsError::TooLarge {
                field: "verify_substeps",
                value: self.verify_substeps as f64,
                max: (MAX_VERIFY_SAMPLES / self.nodes) as f64,
                estimate: format!(
                    "{samples} verification samples at nodes = {}, about {} MB",
                    self.nodes,
                    samples * SAMPLE_BYTES as u128 / 1_000_000
                ),
                flag: "",
            });
        }
        if !(self.verify_tol_rel >= 0.0 && self.verify_tol_rel.is_finite()) {
            return bad("verify_tol_rel", self.verify_tol_rel, "must be >= 0 and finite");
        }
        if !(self.verify_tol_q >= 0.0 && self.verify_tol_q.is_finite()) {
            return bad("verify_tol_q", self.verify_tol_q, "must be >= 0 and finite");
        }
        if !(0.0..1.0).contains(&self.verify_tol_eps) {
            return bad("verify_tol_eps", self.verify_tol_eps, "must lie in [0, 1)");
        }
        pos("verify_tol_terminal", self.verify_tol_terminal)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_roundtrip_toml() {
        let s = OcpSettings::default();
        s.validate().unwrap();
        let text = toml::to_string(&s).unwrap();
        assert_eq!(OcpSettings::from_toml(&text).unwrap(), s);
        let partial = OcpSettings::from_toml("nodes = 100\neps = 0.03\n").unwrap();
        assert_eq!(partial.nodes, 100);
        assert_eq!(partial.eps, 0.03);
        assert_eq!(partial.interior_points, 3);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_rejected() {
        assert!(matches!(OcpSettings::from_toml("nodez = 3"), Err(SettingsError::Parse(_))));
        assert!(matches!(
            OcpSettings::from_toml("verify_substeps = 5"),
            Err(SettingsError::Invalid { field: "verify_substeps", .. })
        ));
        assert!(OcpSettings::from_toml("nodes = 1").is_err());
    }
}
