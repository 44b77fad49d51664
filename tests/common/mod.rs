//! Shared fixtures for the end-to-end tests.
#![allow(dead_code)]

use cuspidal::robot::{self, Convention, Robot};
use rand::{Rng, SeedableRng};

/// Every bundled robot.
pub fn bundled_robots() -> Vec<Robot> {
    robot::bundled_names().into_iter().map(|n| robot::bundled(n).unwrap()).collect()
}

/// Path of a file in tests/data.
pub fn data_path(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// `count` seeded configurations uniformly inside the sampling ranges (limits, or (-pi, pi]
/// for continuous joints).
pub fn random_configs(r: &Robot, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            (0..r.dof())
                .map(|i| {
                    let (lo, hi) = r.sampling_range(i);
                    rng.random_range(lo..hi)
                })
                .collect()
        })
        .collect()
}

/// A fresh temporary directory for one test.
pub fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("cuspidal-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run the `cuspidal` binary; returns (exit code, stdout, stderr).
pub fn run_cli(args: &[&str]) -> (i32, String, String) {
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_cuspidal")).args(args).output().expect("run cuspidal");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Rewrite a standard-DH robot as a modified-DH robot file with the same kinematics:
/// `Rz Tz Tx Rx` chains regroup as `Rx Tx Rz Tz` with the twists and lengths shifted by one
/// joint, and the last `Tx(a_n) Rx(alpha_n)` moves into the tool.
pub fn to_mdh_toml(r: &Robot) -> String {
    let (conv, rows) = r.dh.as_ref().expect("DH robot");
    assert_eq!(*conv, Convention::Dh);
    let n = rows.len();
    let last = rows[n - 1];
    let tool = cuspidal::math::Frame::translation(last.a, 0.0, 0.0)
        .mul(&cuspidal::math::Frame::rot_x(last.alpha))
        .mul(&r.tool);
    let rpy = tool.rpy();
    let brpy = r.base.rpy();
    let mut s = format!(
        "name = \"{}_mdh\"\ntask = \"{}\"\nconvention = \"mdh\"\nchar_length = {:?}\n\
         [base]\nxyz = [{:?}, {:?}, {:?}]\nrpy = [{:?}, {:?}, {:?}]\n\
         [tool]\nxyz = [{:?}, {:?}, {:?}]\nrpy = [{:?}, {:?}, {:?}]\n",
        r.name,
        format!("{:?}", r.task).to_lowercase(),
        r.char_length,
        r.base.pos.x,
        r.base.pos.y,
        r.base.pos.z,
        brpy[0],
        brpy[1],
        brpy[2],
        tool.pos.x,
        tool.pos.y,
        tool.pos.z,
        rpy[0],
        rpy[1],
        rpy[2]
    );
    for i in 0..n {
        let j = &r.joints[i];
        let (a, alpha) = if i == 0 { (0.0, 0.0) } else { (rows[i - 1].a, rows[i - 1].alpha) };
        let l = &j.limits;
        let lim = if l.continuous {
            "continuous = true\n".to_string()
        } else {
            format!("q_min = {:?}\nq_max = {:?}\n", l.q_min, l.q_max)
        };
        let m = &j.inertial;
        s += &format!(
            "[[joints]]\na = {a:?}\nalpha = {alpha:?}\nd = {:?}\noffset = {:?}\nsign = {:?}\n{lim}\
             qd_max = {:?}\nqdd_max = {:?}\njerk_max = {:?}\ntau_max = {:?}\nmass = {:?}\n\
             com = [{:?}, {:?}, {:?}]\ninertia = [{:?}, {:?}, {:?}, {:?}, {:?}, {:?}]\n",
            rows[i].d,
            rows[i].offset,
            j.sign,
            l.qd_max,
            l.qdd_max,
            l.jerk_max,
            l.tau_max,
            m.mass,
            m.com.x,
            m.com.y,
            m.com.z,
            m.inertia[(0, 0)],
            m.inertia[(0, 1)],
            m.inertia[(0, 2)],
            m.inertia[(1, 1)],
            m.inertia[(1, 2)],
            m.inertia[(2, 2)]
        );
    }
    s
}
