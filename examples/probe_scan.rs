use cuspidal::aspects::Domain;
use cuspidal::scan::robot_scan::*;
fn main() {
    let r = cuspidal::robot::bundled("orth3r").unwrap();
    let mut s = ScanSettings::default();
    s.aspects.domain = Domain::Torus;
    s.aspects.resolution = vec![256];
    s.poses = std::env::args().nth(1).unwrap().parse().unwrap();
    s.boundary_fraction = std::env::args().nth(2).unwrap().parse().unwrap();
    let t = std::time::Instant::now();
    let rep = scan_robot(&r, &s).unwrap();
    eprintln!(
        "{:?} cuspidal {} frac {} notes {:?}",
        t.elapsed(),
        rep.cuspidal,
        rep.change_fraction,
        rep.notes
    );
}
