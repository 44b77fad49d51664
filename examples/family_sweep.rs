//! A small family of orthogonal 3R robots (`a1 = d2 = 1`, `a2` and `a3` varied across the
//! cuspidal / non-cuspidal boundary): the cuspidality verdict of each robot from its aspect map
//! (with a verified witness) and from its cusp points. Families can also be grids of ranges
//! (`[[grid]]`, see `experiments/orth3r_family.toml`) and run as resumable sweeps (`cuspidal sweep`).
//!
//! `cargo run --release --example family_sweep`

use cuspidal::aspects::{AspectSettings, Domain};
use cuspidal::scan::family::Family;
use cuspidal::scan::robot_scan::{scan_robot, ScanSettings};

const FAMILY: &str = r#"
name = "orth3r_small"
base = "orth3r"
[[robots]]
a1 = 1.0
d2 = 1.0
a2 = 0.4
a3 = 0.5
[[robots]]
a1 = 1.0
d2 = 1.0
a2 = 0.4
a3 = 3.5
[[robots]]
a1 = 1.0
d2 = 1.0
a2 = 1.6
a3 = 0.5
[[robots]]
a1 = 1.0
d2 = 1.0
a2 = 1.6
a3 = 3.5
[[robots]]
a1 = 1.0
d2 = 1.0
a2 = 1.0
a3 = 2.0
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let fam = Family::parse(FAMILY, "orth3r_small.toml", std::path::Path::new("."))?;
    let mut s = ScanSettings { poses: 300, ..Default::default() };
    s.aspects = AspectSettings { domain: Domain::Torus, eps: 1e-4, resolution: vec![96], ..s.aspects };
    println!("{:>3} {:>6} {:>6}  {:<12} {:<12}", "#", "a2", "a3", "map verdict", "cusp verdict");
    let mut agree = 0;
    for i in 0..fam.len() {
        let r = fam.robot(i)?;
        let rep = scan_robot(&r, &s)?;
        let cusp = rep.cusp.as_ref().map(|c| c.cuspidal);
        agree += usize::from(cusp == Some(rep.cuspidal));
        let v =
            |p: &str| fam.params.iter().position(|x| x == p).map(|k| fam.members[i][k]).unwrap_or(f64::NAN);
        println!("{i:3} {:6.3} {:6.3}  {:<12} {:<12}", v("a2"), v("a3"), rep.cuspidal, format!("{cusp:?}"));
    }
    println!("map and cusp verdicts agree on {agree} of {} robots", fam.len());
    Ok(())
}
