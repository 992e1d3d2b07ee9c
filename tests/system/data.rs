//! The data the project ships (data/README.md) is in the repository, whole.

use crate::common;
use crate::common::shared;
#[test]
fn the_cmu_capture_is_here_with_its_credit() {
    let _machine = shared();
    let text = std::fs::read_to_string(common::repo().join("data/mocap/cmu_131_01_scaled.bvh")).unwrap();
    assert!(text.starts_with("HIERARCHY\nROOT Hips"), "a BVH hierarchy");
    let frames: usize =
        text.lines().find_map(|l| l.strip_prefix("Frames:")).map(|n| n.trim().parse().unwrap()).expect("Frames:");
    assert_eq!(frames, 995);
    let motion = text.lines().skip_while(|l| !l.starts_with("Frame Time:")).skip(1);
    assert_eq!(motion.filter(|l| !l.trim().is_empty()).count(), frames, "one line per frame");
    let credit = std::fs::read_to_string(common::repo().join("data/README.md")).unwrap();
    assert!(credit.contains("obtained from mocap.cs.cmu.edu") && credit.contains("NSF EIA-0196217"));
}

#[test]
fn the_photo_of_a_person_is_here_with_its_credit() {
    let _machine = shared();
    let png = std::fs::read(common::repo().join("data/images/astronaut.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "a PNG");
    // IHDR: width and height, big-endian, at bytes 16..24.
    let (w, h) =
        (u32::from_be_bytes(png[16..20].try_into().unwrap()), u32::from_be_bytes(png[20..24].try_into().unwrap()));
    assert_eq!((w, h), (512, 512));
    let credit = std::fs::read_to_string(common::repo().join("data/README.md")).unwrap();
    assert!(credit.contains("images/astronaut.png") && credit.contains("NASA") && credit.contains("public domain"));
}
