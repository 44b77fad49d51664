//! Figures that do not mislead (issue 14, items 9-12), end to end through the binary: the
//! default slice of a 6R picture is nonsingular and printed, and a sliced picture with paths
//! carries the trace strip under it.

use super::common::{run_cli, temp_dir};

/// PNG width and height from the IHDR chunk.
fn png_size(p: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[1..4], b"PNG");
    let w = u32::from_be_bytes([b[16], b[17], b[18], b[19]]);
    let h = u32::from_be_bytes([b[20], b[21], b[22], b[23]]);
    (w, h)
}

/// Issue 14.10: `aspects crx10ial --domain limits --png` no longer draws the wrist-singular
/// slice q4 = q5 = 0; it prints the slice it chose and how much of it is nonsingular.
#[test]
fn crx_default_slice_is_printed_and_nonsingular() {
    let d = temp_dir("plot-slice");
    let png = d.join("crx.png");
    let (code, out, err) = run_cli(&[
        "aspects",
        "crx10ial",
        "--domain",
        "limits",
        "--resolution",
        "12",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let line =
        out.lines().find(|l| l.starts_with("picture: slice at q4 = ")).unwrap_or_else(|| panic!("{out}"));
    assert!(!line.contains("q4 = 0.000, q5 = 0.000"), "{line}");
    assert!(line.contains("default; --slice to choose"), "{line}");
    let pct: f64 = line.split("mu >= eps on ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(pct >= 50.0, "{line}");
    assert_eq!(png_size(&png), (1200, 860));
    // The JSON names it too.
    let (code, out, _) = run_cli(&[
        "aspects",
        "crx10ial",
        "--domain",
        "limits",
        "--resolution",
        "12",
        "--png",
        png.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["picture_slice"].as_str().unwrap().starts_with("picture: slice at q4 = "), "{v}");
    std::fs::remove_dir_all(&d).unwrap();
}

/// Issue 14.9: a picture of paths on a sliced map (the CRX has four relevant joints) carries
/// the strip with s det(DJ) along each path; a 3R picture (the whole map) does not need it.
#[test]
fn sliced_path_pictures_carry_the_trace_strip() {
    let d = temp_dir("plot-strip");
    let png = d.join("crx.png");
    let (code, out, err) = run_cli(&[
        "connect",
        "crx10ial",
        "--q0=-0.7135,3.1168,0.9131,-1.2181,-2.1943,-1.2099",
        "--same-pose",
        "--resolution",
        "16",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("CONNECTED"), "{out}");
    assert_eq!(png_size(&png), (1200, 1240), "the strip is under the map");
    let png3 = d.join("nonorth3r.png");
    let (code, _, err) = run_cli(&[
        "connect",
        "nonorth3r",
        "--q0",
        "0.62753,1.01262,2.60279",
        "--same-pose",
        "--png",
        png3.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(png_size(&png3), (1200, 860));
    std::fs::remove_dir_all(&d).unwrap();
}
