//! Robot loading, validation and kinematics (issue: foundation).

use crate::common::*;
use cuspidal::kinematics::{self, det_j, det_j_gradient, fk, jacobian};
use cuspidal::math::Frame;
use cuspidal::robot::{self, Robot, Task};
use nalgebra::{Matrix3, Vector3};

/// Finite-difference step (rad) and tolerance for the Jacobian check: central differences have
/// error O(h^2) ~ 1e-10 relative; we allow 1e-7 absolute on entries of size <= ~2 m.
const FD_H: f64 = 1e-5;
const FD_TOL_J: f64 = 1e-7;

fn fd_jacobian(r: &Robot, q: &[f64]) -> nalgebra::Matrix6<f64> {
    let n = r.dof();
    let mut jm = nalgebra::Matrix6::zeros();
    let t0 = fk(r, q);
    for i in 0..n {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[i] += FD_H;
        qm[i] -= FD_H;
        let tp = fk(r, &qp);
        let tm = fk(r, &qm);
        let v = (tp.pos - tm.pos) / (2.0 * FD_H);
        // dR/dq R^T = [w]x
        let dr = (tp.rot - tm.rot) / (2.0 * FD_H);
        let w: Matrix3<f64> = dr * t0.rot.transpose();
        let wv = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5;
        jm.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        jm.fixed_view_mut::<3, 1>(3, i).copy_from(&wv);
    }
    jm
}

#[test]
fn jacobian_matches_finite_differences_on_every_bundled_robot() {
    for r in bundled_robots() {
        let mut worst: f64 = 0.0;
        for q in random_configs(&r, 1000, 11) {
            let ja = jacobian(&r, &q);
            let jf = fd_jacobian(&r, &q);
            let rows = if r.task == Task::Position { 3 } else { 6 };
            for i in 0..rows {
                for j in 0..r.dof() {
                    worst = worst.max((ja[(i, j)] - jf[(i, j)]).abs());
                }
            }
        }
        assert!(worst < FD_TOL_J, "{}: max |J - J_fd| = {worst:e}", r.name);
    }
}

#[test]
fn det_j_gradient_matches_finite_differences_on_every_bundled_robot() {
    for r in bundled_robots() {
        let mut worst: f64 = 0.0;
        for q in random_configs(&r, 1000, 12) {
            let (d, g) = det_j_gradient(&r, &q);
            assert!((d - det_j(&r, &q)).abs() <= 1e-12 * (1.0 + d.abs()));
            for i in 0..r.dof() {
                let fd = cuspidal::math::central_diff(|x| det_j(&r, x), &q, i, FD_H);
                worst = worst.max((g[i] - fd).abs());
            }
        }
        // det J is O(1) m^3 with O(1) derivatives: O(h^2) = 1e-10 truncation, 1e-11 rounding.
        assert!(worst < 1e-7, "{}: max |grad - fd| = {worst:e}", r.name);
    }
}

#[test]
fn det_j_gradient_is_valid_at_a_singularity() {
    // orth3r at q3 = 0 with q2 chosen on det J = 0: find a singular point by bisection on q2
    // and check the gradient there against finite differences (adjugate formula, no inverse).
    let r = robot::bundled("orth3r").unwrap();
    let f = |q2: f64| det_j(&r, &[0.3, q2, 1.0]);
    let (mut lo, mut hi) = (-3.0, 3.0);
    let mut found = false;
    let mut q2 = -3.0;
    while q2 < 3.0 {
        if f(q2) * f(q2 + 0.05) < 0.0 {
            lo = q2;
            hi = q2 + 0.05;
            found = true;
            break;
        }
        q2 += 0.05;
    }
    assert!(found, "no sign change of det J along q2");
    for _ in 0..80 {
        let m = 0.5 * (lo + hi);
        if f(lo) * f(m) <= 0.0 {
            hi = m
        } else {
            lo = m
        }
    }
    let q = [0.3, 0.5 * (lo + hi), 1.0];
    let (d, g) = det_j_gradient(&r, &q);
    assert!(d.abs() < 1e-12, "not singular: {d}");
    for i in 0..3 {
        let fd = cuspidal::math::central_diff(|x| det_j(&r, x), &q, i, FD_H);
        assert!((g[i] - fd).abs() < 1e-7, "joint {i}: {} vs {fd}", g[i]);
    }
    assert!(g[1].abs() > 1e-3, "gradient vanishes at a regular singular point");
}

#[test]
fn standard_and_modified_dh_agree() {
    // orth3r written in modified DH by hand (tests/data/orth3r_mdh.toml), and every bundled
    // robot converted programmatically: identical tool positions.
    let std3 = robot::bundled("orth3r").unwrap();
    let mdh3 = robot::load(&data_path("orth3r_mdh.toml")).unwrap();
    for q in random_configs(&std3, 1000, 13) {
        let (dp, da) = fk(&std3, &q).distance(&fk(&mdh3, &q));
        assert!(dp < 1e-12 && da < 1e-12, "orth3r std vs mdh: {dp:e} m, {da:e} rad");
    }
    for r in bundled_robots() {
        let mdh =
            robot::file::RobotFile::parse(&to_mdh_toml(&r), "converted").unwrap().build("converted").unwrap();
        for q in random_configs(&r, 200, 14) {
            let (dp, da) = fk(&r, &q).distance(&fk(&mdh, &q));
            assert!(dp < 1e-12 && da < 1e-12, "{}: std vs mdh {dp:e} m {da:e} rad", r.name);
            let d1 = det_j(&r, &q);
            assert!((d1 - det_j(&mdh, &q)).abs() < 1e-12 * (1.0 + d1.abs()));
        }
    }
}

#[test]
fn ur10_urdf_matches_toml() {
    let toml = robot::bundled("ur10").unwrap();
    let urdf = robot::load(&data_path("ur10.urdf")).unwrap();
    assert_eq!(urdf.dof(), 6);
    assert_eq!(urdf.task, Task::Pose);
    // The fixture writes no joint axis as z.
    let mut non_z = 0;
    for (_, w) in urdf.axis_lines_at_zero() {
        if (w - Vector3::z()).norm() > 1e-6 && (w + Vector3::z()).norm() > 1e-6 {
            non_z += 1;
        }
    }
    assert!(non_z >= 3, "fixture should exercise non-z axes");
    for q in random_configs(&toml, 1000, 15) {
        let (dp, da) = fk(&toml, &q).distance(&fk(&urdf, &q));
        assert!(dp < 1e-12 && da < 1e-12, "UR10 URDF vs TOML: {dp:e} m, {da:e} rad");
        // Inertials are placed at the same world points.
        let lt = kinematics::link_frames(&toml, &q);
        let lu = kinematics::link_frames(&urdf, &q);
        for i in 0..6 {
            let ct = lt[i].apply(&toml.joints[i].inertial.com);
            let cu = lu[i].apply(&urdf.joints[i].inertial.com);
            assert!((ct - cu).norm() < 1e-12, "link {i} COM differs by {:e}", (ct - cu).norm());
            let it = lt[i].rot * toml.joints[i].inertial.inertia * lt[i].rot.transpose();
            let iu = lu[i].rot * urdf.joints[i].inertial.inertia * lu[i].rot.transpose();
            assert!((it - iu).norm() < 1e-12, "link {i} world inertia differs");
        }
    }
    for i in 0..6 {
        assert_eq!(toml.joints[i].limits.q_min, urdf.joints[i].limits.q_min);
        assert_eq!(toml.joints[i].limits.tau_max, urdf.joints[i].limits.tau_max);
    }
}

#[test]
fn det_j_ignores_q1_and_qn_and_relevance_is_reported() {
    for r in bundled_robots() {
        let n = r.dof();
        for q in random_configs(&r, 300, 16) {
            let d0 = det_j(&r, &q);
            let mut irrelevant = vec![0];
            if r.task == Task::Pose {
                irrelevant.push(n - 1);
            }
            for &i in &irrelevant {
                let mut q2 = q.clone();
                q2[i] += 1.234;
                let d1 = det_j(&r, &q2);
                assert!(
                    (d0 - d1).abs() < 1e-12 * (1.0 + d0.abs()),
                    "{}: det J moved with q{}",
                    r.name,
                    i + 1
                );
            }
        }
        let rel = kinematics::relevant_joints(&r);
        assert!(!rel[0], "{}: q1 reported relevant", r.name);
        if r.task == Task::Pose {
            assert!(!rel[n - 1], "{}: q_n reported relevant", r.name);
        }
        let expected: Vec<usize> = match r.name.as_str() {
            "orth3r" | "nonorth3r" => vec![2, 3],
            "jaco2s6" => vec![2, 3, 5], // spherical wrist: det J = f(q2, q3, q5)
            _ => vec![2, 3, 4, 5],
        };
        let got: Vec<usize> = (0..n).filter(|&i| rel[i]).map(|i| i + 1).collect();
        assert_eq!(got, expected, "{}", r.name);
    }
}

#[test]
fn nonorth3r_readings() {
    let parallel = |r: &Robot, a: usize, b: usize| {
        let l = r.axis_lines_at_zero();
        l[a].1.cross(&l[b].1).norm() < 1e-12
    };
    let literal = robot::load(&data_path("nonorth3r_literal.toml")).unwrap();
    let shipped = robot::bundled("nonorth3r").unwrap();
    assert!(parallel(&literal, 0, 1), "literal reading: axes 1, 2 must be parallel");
    assert!(!parallel(&shipped, 0, 1) && !parallel(&shipped, 1, 2), "shipped reading has no parallel axes");
    // Literal reading: the tool height along axis 1 depends on q3 only (the IK splits).
    let l = literal.axis_lines_at_zero();
    let z1 = l[0].1;
    for q in random_configs(&literal, 50, 17) {
        let h0 = fk(&literal, &q).pos.dot(&z1);
        let h1 = fk(&literal, &[q[0] + 0.7, q[1] - 1.1, q[2]]).pos.dot(&z1);
        assert!((h0 - h1).abs() < 1e-12);
    }
}

#[test]
fn frames_of_bundled_robots_match_reference_values() {
    // robots.md 1.1: CRX zero pose flange at (0.70, -0.15, 0.955) (URDF [F1]).
    let crx = robot::bundled("crx10ial").unwrap();
    let p = fk(&crx, &[0.0; 6]).pos;
    assert!((p - Vector3::new(0.70, -0.15, 0.955)).norm() < 1e-12, "{p}");
    // UR10 zero pose: (a2 + a3, -(d4 + d6), d1 - d5) in UR's base frame.
    let ur = robot::bundled("ur10").unwrap();
    let p = fk(&ur, &[0.0; 6]).pos;
    assert!((p - Vector3::new(-1.1843, -0.256141, 0.0116)).norm() < 1e-12, "{p}");
    let _ = Frame::identity();
}

/// One malformed variant of a valid file: (tag, file name, text, words the error must contain).
fn malformed_cases() -> Vec<(&'static str, &'static str, String, Vec<&'static str>)> {
    let base = std::fs::read_to_string(format!("{}/robots/orth3r.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let urdf = std::fs::read_to_string(data_path("ur10.urdf")).unwrap();
    let first_joint = base.find("[[joints]]").unwrap();
    let (head, joints) = base.split_at(first_joint);
    let j1 = |from: &str, to: &str| -> String {
        // replace within the first joint only
        let end = joints[10..].find("[[joints]]").unwrap() + 10;
        let (a, b) = joints.split_at(end);
        assert!(a.contains(from), "fixture lacks `{from}`");
        format!("{head}{}{b}", a.replacen(from, to, 1))
    };
    // Remove the <inertial> block of the first moving link of the URDF.
    let no_inertial = {
        let s = urdf.find("<inertial>").unwrap();
        let e = urdf[s..].find("</inertial>").unwrap() + s + "</inertial>".len();
        format!("{}{}", &urdf[..s], &urdf[e..])
    };
    let no_limit = {
        let s = urdf.find("<limit").unwrap();
        let e = urdf[s..].find("/>").unwrap() + s + 2;
        format!("{}{}", &urdf[..s], &urdf[e..])
    };
    vec![
        ("missing field", "r.toml", j1("qd_max = 2.0944\n", ""), vec!["qd_max"]),
        ("bad length", "r.toml", j1("com = [0.021, 0.0, 0.027]", "com = [0.021, 0.0]"), vec!["com", "3"]),
        ("NaN", "r.toml", j1("mass = 7.1", "mass = nan"), vec!["mass", "finite"]),
        ("reversed limits", "r.toml", j1("q_max = \"2*pi\"", "q_max = \"-2*pi\""), vec!["q_min", "below"]),
        (
            "inertia not positive definite",
            "r.toml",
            j1("inertia = [0.03408,", "inertia = [-0.03408,"),
            vec!["inertia", "positive definite"],
        ),
        (
            "triangle inequality",
            "r.toml",
            j1(
                "inertia = [0.03408, 0.00002, -0.00425, 0.03529, 0.00008, 0.02156]",
                "inertia = [0.01, 0.0, 0.0, 0.01, 0.0, 0.05]",
            ),
            vec!["triangle"],
        ),
        ("negative mass", "r.toml", j1("mass = 7.1", "mass = -7.1"), vec!["mass", "> 0"]),
        ("unknown key", "r.toml", j1("mass = 7.1", "mass = 7.1\nmas = 3"), vec!["unknown field", "mas"]),
        ("bad expression", "r.toml", j1("alpha = \"-pi/2\"", "alpha = \"-pi/\""), vec!["alpha"]),
        (
            "wrong joint count",
            "r.toml",
            base.replace("task = \"position\"", "task = \"pose\"\nchar_length = 1.0"),
            vec!["joints", "6"],
        ),
        ("not TOML", "r.toml", "name = [".to_string(), vec!["r.toml"]),
        ("broken URDF", "r.urdf", urdf.replacen("</robot>", "", 1), vec!["XML"]),
        ("URDF link without inertial", "r.urdf", no_inertial, vec!["inertial"]),
        ("URDF joint without limit", "r.urdf", no_limit, vec!["limit"]),
    ]
}

#[test]
fn malformed_robot_files_fail_with_named_errors_and_cli_exits_2() {
    let dir = temp_dir("malformed");
    let cases = malformed_cases();
    assert!(cases.len() >= 10);
    for (k, (tag, name, text, words)) in cases.into_iter().enumerate() {
        let path = dir.join(format!("{k}_{name}"));
        std::fs::write(&path, &text).unwrap();
        let p = path.to_str().unwrap();
        let err = match robot::load(p) {
            Ok(_) => panic!("{tag}: loaded without error"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(p), "{tag}: error does not name the file: {err}");
        for w in words {
            assert!(err.contains(w), "{tag}: error `{err}` does not mention `{w}`");
        }
        let (code, _, stderr) = run_cli(&["robot", "show", p]);
        assert_eq!(code, 2, "{tag}: exit code {code}, stderr {stderr}");
        assert!(stderr.contains("error"), "{tag}: {stderr}");
        assert!(!stderr.contains("panicked"), "{tag}: panic: {stderr}");
    }
}

#[test]
fn joint_errors_name_the_joint() {
    let text =
        std::fs::read_to_string(format!("{}/robots/crx10ial.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let bad = text.replacen("q_min = -4.71239", "q_min = 4.8", 1);
    let e = robot::file::RobotFile::parse(&bad, "x.toml").unwrap().build("x.toml").unwrap_err().to_string();
    assert!(e.contains("joint 'J3' (index 2)") && e.contains("q_min"), "{e}");
}

#[test]
fn cli_fk_and_show() {
    let (code, out, err) = run_cli(&["fk", "orth3r", "--q", "-0.5,1.2,3", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let r = robot::bundled("orth3r").unwrap();
    let q = [-0.5, 1.2, 3.0];
    let p = fk(&r, &q).pos;
    for k in 0..3 {
        assert!((v["position"][k].as_f64().unwrap() - p[k]).abs() < 1e-12);
    }
    assert!((v["det_j"].as_f64().unwrap() - det_j(&r, &q)).abs() < 1e-12);
    let (code, out, _) = run_cli(&["fk", "orth3r", "--q", "90,0,-90", "--deg", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let p = fk(&r, &[std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2]).pos;
    assert!((v["position"][0].as_f64().unwrap() - p[0]).abs() < 1e-12);
    let (code, _, err) = run_cli(&["fk", "orth3r", "--q", "1,2"]);
    assert_eq!(code, 2);
    assert!(err.contains("3 joints"), "{err}");
    let (code, _, _) = run_cli(&["fk", "orth3r", "--q", "1,x,2"]);
    assert_eq!(code, 2);
    let (code, _, err) = run_cli(&["robot", "show", "no_such_robot"]);
    assert_eq!(code, 2);
    assert!(err.contains("bundled"), "{err}");
    let (code, out, _) = run_cli(&["robot", "show", "crx10ial", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["relevant_joints"], serde_json::json!([2, 3, 4, 5]));
    assert_eq!(v["dof"], 6);
}

// ---- Issue 15: reliability at the edges (loaders) ----

fn orth3r_text() -> String {
    std::fs::read_to_string(format!("{}/robots/orth3r.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn ur10_urdf_text() -> String {
    std::fs::read_to_string(data_path("ur10.urdf")).unwrap()
}

fn toml_err(text: &str) -> String {
    match robot::file::RobotFile::parse(text, "r.toml").and_then(|f| f.build("r.toml")) {
        Ok(_) => panic!("loaded without error:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn urdf_err(text: &str) -> String {
    match robot::urdf::parse_urdf(text, "r.urdf", &robot::urdf::UrdfOptions::default()) {
        Ok(_) => panic!("loaded without error"),
        Err(e) => e.to_string(),
    }
}

/// 15.10: absurd but finite numbers in a robot TOML are refused at load, naming the field
/// (they used to pass and panic later in kinematics or scan).
#[test]
fn absurd_numbers_in_robot_toml_are_refused_naming_the_field() {
    let base = orth3r_text();
    let cases: Vec<(String, &str)> = vec![
        (
            base.replacen("q_min = \"-2*pi\"", "q_min = -1e308", 1).replacen(
                "q_max = \"2*pi\"",
                "q_max = 1e308",
                1,
            ),
            "q_min",
        ),
        (base.replacen("a = 1.0", "a = 1e300", 1), "field `a`"),
        (base.replacen("d = 0.5", "d = -1e300", 1), "field `d`"),
        (base.replacen("alpha = \"pi/2\"", "alpha = 1e300", 1), "field `alpha`"),
        (base.replacen("qd_max = 2.0944", "qd_max = 1e300", 1), "field `qd_max`"),
        (base.replacen("tau_max = 330.0", "tau_max = 1e300", 1), "field `tau_max`"),
        (base.replacen("mass = 7.1", "mass = 1e300", 1), "field `mass`"),
        (base.replacen("com = [0.021, 0.0, 0.027]", "com = [0.021, 1e300, 0.027]", 1), "field `com`"),
        (base.replacen("viscous = 5.0", "viscous = 1e300", 1), "field `viscous`"),
        (base.replacen("coulomb_smoothing = 0.02", "coulomb_smoothing = 1e-300", 1), "coulomb_smoothing"),
        (
            base.replacen(
                "coulomb_smoothing = 0.02",
                "coulomb_smoothing = 0.02\ngravity = [0, 0, -1e300]",
                1,
            ),
            "gravity",
        ),
        (
            base.replacen(
                "coulomb_smoothing = 0.02",
                "coulomb_smoothing = 0.02\n[tool]\nxyz = [1e300, 0, 0]",
                1,
            ),
            "tool.xyz",
        ),
        (base.replacen("a = 1.0", "a = inf", 1), "not finite"),
    ];
    for (text, word) in cases {
        let e = toml_err(&text);
        assert!(e.contains(word) && e.contains("r.toml"), "`{e}` lacks `{word}`");
    }
    // The reproduction of the issue: `robot show` panicked; now exit 2 with the field named.
    let dir = temp_dir("absurd_numbers");
    let p = dir.join("big.toml");
    std::fs::write(
        &p,
        base.replace("q_min = \"-2*pi\"", "q_min = -1e308").replace("q_max = \"2*pi\"", "q_max = 1e308"),
    )
    .unwrap();
    let (code, _, stderr) = run_cli(&["robot", "show", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("q_min") && !stderr.contains("panicked"), "{stderr}");
}

/// 15.17: the number expressions refuse trailing text (`90degdeg` was read as 0.027 rad).
#[test]
fn number_expressions_refuse_trailing_garbage() {
    use robot::file::parse_num_expr;
    assert!((parse_num_expr("90deg").unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!((parse_num_expr(" -pi / 2 ").unwrap() + std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert_eq!(parse_num_expr("2*pi").unwrap(), 2.0 * std::f64::consts::PI);
    assert_eq!(parse_num_expr("-1.5e-3").unwrap(), -1.5e-3);
    for bad in
        ["90degdeg", "1 2", "pi pi", "inf", "nan", "1e308*10", "1/0", "--", "2*", "deg", "1e", "0x10", "1,5"]
    {
        let e = parse_num_expr(bad).unwrap_err();
        assert!(e.contains(bad), "{bad}: {e}");
    }
    let e = toml_err(&orth3r_text().replacen("alpha = \"-pi/2\"", "alpha = \"90degdeg\"", 1));
    assert!(e.contains("field `alpha`") && e.contains("90degdeg"), "{e}");
}

/// 15.17: control characters in names are refused at load (they were printed raw).
#[test]
fn control_characters_in_names_are_refused() {
    let base = orth3r_text();
    let e = toml_err(&base.replacen("name = \"orth3r\"", "name = \"evil\\u001b[2J\"", 1));
    assert!(e.contains("field `name`") && e.contains("control"), "{e}");
    let e = toml_err(&base.replacen("name = \"j2\"", "name = \"j\\u0007\"", 1));
    assert!(e.contains("joints[1].name") && e.contains("control"), "{e}");
    let e = toml_err(&base.replacen("name = \"j2\"", "name = \"j1\"", 1));
    assert!(e.contains("used twice"), "{e}");
    let u = ur10_urdf_text();
    let e = urdf_err(&u.replacen("<robot name=\"ur10_rotated_frames\">", "<robot name=\"a&#9;b\">", 1));
    assert!(e.contains("robot name") && e.contains("control"), "{e}");
    let e = urdf_err(&u.replace("link_2", "link&#10;2"));
    assert!(e.contains("link name") && e.contains("control"), "{e}");
    let e = Scene::parse("[[obstacles]]\nname = \"a\\u001bb\"\nshape = \"sphere\"\nradius = 1\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("obstacles[0].name") && e.contains("control"), "{e}");
}

use cuspidal::collision::Scene;

/// 15.10 and 15.15: URDF numbers are finite and in range, malformed ones are "not a number",
/// duplicate links are named as such.
#[test]
fn urdf_numbers_are_checked_and_named() {
    let u = ur10_urdf_text();
    let lim = "<limit lower=\"-6.283185307179586\" upper=\"6.283185307179586\" velocity=\"2.0944\" effort=\"330.0\"/>";
    let dynamics = "<dynamics damping=\"5.0\" friction=\"10.0\"/>";
    assert!(u.contains(lim) && u.contains(dynamics));
    let with_limit = |l: &str| u.replacen(lim, l, 1);
    let with_dyn = |d: &str| u.replacen(dynamics, d, 1);
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            with_limit("<limit lower=\"NaN\" upper=\"1\" velocity=\"2\" effort=\"3\"/>"),
            vec!["limit.lower", "not finite"],
        ),
        (
            with_limit("<limit lower=\"-inf\" upper=\"inf\" velocity=\"2\" effort=\"3\"/>"),
            vec!["limit.lower", "not finite"],
        ),
        (
            with_limit("<limit lower=\"-1e308\" upper=\"1e308\" velocity=\"2\" effort=\"3\"/>"),
            vec!["limit.lower", "1000"],
        ),
        (
            with_limit("<limit lower=\"abc\" upper=\"1\" velocity=\"2\" effort=\"3\"/>"),
            vec!["limit.lower", "`abc` is not a number"],
        ),
        (
            with_limit("<limit lower=\"-1\" upper=\"1\" velocity=\"nan\" effort=\"3\"/>"),
            vec!["limit.velocity", "not finite"],
        ),
        (
            with_limit("<limit lower=\"-1\" upper=\"1\" velocity=\"inf\" effort=\"3\"/>"),
            vec!["limit.velocity", "not finite"],
        ),
        (
            with_limit("<limit lower=\"-1\" upper=\"1\" velocity=\"1e300\" effort=\"3\"/>"),
            vec!["limit.velocity"],
        ),
        (
            with_limit("<limit lower=\"-1\" upper=\"1\" velocity=\"2\" effort=\"nan\"/>"),
            vec!["limit.effort", "not finite"],
        ),
        (with_dyn("<dynamics damping=\"-1\" friction=\"10.0\"/>"), vec!["dynamics.damping", ">= 0"]),
        (with_dyn("<dynamics damping=\"nan\" friction=\"10.0\"/>"), vec!["dynamics.damping", "not finite"]),
        (with_dyn("<dynamics damping=\"5\" friction=\"inf\"/>"), vec!["dynamics.friction", "not finite"]),
        (with_dyn("<dynamics damping=\"five\" friction=\"1\"/>"), vec!["dynamics.damping", "not a number"]),
        (u.replacen("<mass value=\"7.1\"/>", "<mass value=\"1e300\"/>", 1), vec!["link 'link_1'", "mass"]),
        (
            u.replacen(
                "<origin xyz=\"0.0 0.0 0.0\" rpy=\"0.3 -0.7 1.1\"/>",
                "<origin xyz=\"1e300 0.0 0.0\" rpy=\"0.3 -0.7 1.1\"/>",
                1,
            ),
            vec!["shoulder_pan_joint", "origin.xyz"],
        ),
        (
            u.replacen("<link name=\"link_2\">", "<link name=\"link_1\"/>\n<link name=\"link_2\">", 1),
            vec!["duplicate link name 'link_1'"],
        ),
    ];
    let opts = robot::urdf::UrdfOptions { qdd_max: f64::NAN, ..Default::default() };
    let e = robot::urdf::parse_urdf(&u, "r.urdf", &opts).unwrap_err().to_string();
    assert!(e.contains("options.qdd_max") && e.contains("not finite"), "{e}");
    for (text, words) in cases {
        let e = urdf_err(&text);
        for w in &words {
            assert!(e.contains(w) && e.contains("r.urdf"), "`{e}` lacks `{w}`");
        }
        assert!(!e.contains("kinematic loop"), "{e}");
    }
}

/// A URDF with `levels` diamond levels: link i has two children (a, b) that both lead to link
/// i+1 (two parent joints). The old chain search took 2^levels steps.
fn diamond_urdf(levels: usize) -> String {
    let inertial = "<inertial><mass value=\"1\"/><inertia ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"/></inertial>";
    let joint = |name: String, p: String, c: String| {
        format!("<joint name=\"{name}\" type=\"revolute\"><parent link=\"{p}\"/><child link=\"{c}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" velocity=\"1\" effort=\"1\"/></joint>\n")
    };
    let mut s = String::from("<robot name=\"diamond\">\n<link name=\"l0\"/>\n");
    for i in 0..levels {
        for x in ["a", "b"] {
            s += &format!("<link name=\"l{i}{x}\">{inertial}</link>\n");
            s += &joint(format!("j{i}{x}"), format!("l{i}"), format!("l{i}{x}"));
            s += &joint(format!("k{i}{x}"), format!("l{i}{x}"), format!("l{}", i + 1));
        }
        s += &format!("<link name=\"l{}\">{inertial}</link>\n", i + 1);
    }
    s + "</robot>\n"
}

/// 15.13: two parent joints and loops are errors found in linear time; deep XML nesting is
/// refused before parsing (it overflowed the stack); a long chain loads in linear time.
#[test]
fn urdf_graph_errors_are_fast_and_named() {
    let t = std::time::Instant::now();
    let e = urdf_err(&diamond_urdf(60));
    assert!(e.contains("has two parent joints"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 2.0, "diamond took {:?}", t.elapsed());
    eprintln!("60-level diamond URDF refused in {:?}", t.elapsed());

    let u = ur10_urdf_text();
    // A loop: the base gets a parent from the last link (no root left, then a cycle).
    let looped = u.replacen("</robot>", "<joint name=\"back\" type=\"fixed\"><parent link=\"link_3\"/><child link=\"base_link\"/></joint></robot>", 1);
    let e = urdf_err(&looped);
    assert!(e.contains("kinematic loop"), "{e}");

    // 20,000 nested elements: refused by the depth scan, in a thread with a small stack.
    let deep = format!("<robot name=\"x\">{}{}</robot>", "<a>".repeat(20_000), "</a>".repeat(20_000));
    let t = std::time::Instant::now();
    let e = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(move || urdf_err(&deep))
        .unwrap()
        .join()
        .expect("no stack overflow or panic");
    assert!(e.contains("nested deeper than"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 2.0);
    eprintln!("20,000 nested elements refused in {:?}", t.elapsed());

    // A chain of 5,000 fixed joints ending in three revolute ones loads quickly (the old
    // search gave up at 200 joints).
    let inertial = "<inertial><mass value=\"1\"/><inertia ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"/></inertial>";
    let mut s = String::from("<robot name=\"long\">\n<link name=\"l0\"/>\n");
    for i in 0..5003 {
        let kind = if i < 5000 { "fixed" } else { "revolute" };
        s += &format!("<link name=\"l{}\">{inertial}</link>\n", i + 1);
        s += &format!("<joint name=\"j{i}\" type=\"{kind}\"><parent link=\"l{i}\"/><child link=\"l{}\"/><origin xyz=\"0 0 0.0001\"/><limit lower=\"-1\" upper=\"1\" velocity=\"1\" effort=\"1\"/></joint>\n", i + 1);
    }
    s += "</robot>\n";
    let t = std::time::Instant::now();
    let r = robot::urdf::parse_urdf(&s, "long.urdf", &robot::urdf::UrdfOptions::default()).unwrap();
    assert_eq!(r.dof(), 3);
    assert!(t.elapsed().as_secs_f64() < 2.0, "long chain took {:?}", t.elapsed());
    eprintln!("5,003-joint chain loaded in {:?}", t.elapsed());
}

/// 15.13: the convex hull check is O(n log n): 3,000 points (25 s with the old O(n^3) test)
/// validate well within 2 s, and coplanar points are still refused.
#[test]
fn convex_hull_check_is_fast_and_refuses_flat_sets() {
    let mut pts = Vec::new();
    for k in 0..3000 {
        // Fibonacci sphere of radius 0.1 m.
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / 3000.0;
        let r = (1.0 - z * z).sqrt();
        let phi = k as f64 * 2.399963229728653;
        pts.push(format!("[{}, {}, {}]", 0.1 * r * phi.cos(), 0.1 * r * phi.sin(), 0.1 * z));
    }
    let text = format!("[[obstacles]]\nname = \"blob\"\nshape = \"convex\"\npoints = [{}]\n", pts.join(", "));
    let t = std::time::Instant::now();
    let s = Scene::parse(&text, "hull.toml").unwrap();
    assert_eq!(s.obstacles.len(), 1);
    assert!(t.elapsed().as_secs_f64() < 2.0, "3000-point hull took {:?}", t.elapsed());
    eprintln!("3,000-point convex hull validated in {:?}", t.elapsed());
    let flat = "[[obstacles]]\nshape = \"convex\"\npoints = [[0,0,0],[1,0,0],[0,1,0],[1,1,0],[0.5,0.5,0]]\n";
    let e = Scene::parse(flat, "flat.toml").unwrap_err().to_string();
    assert!(e.contains("obstacles[0].points") && e.contains("coplanar"), "{e}");
}
