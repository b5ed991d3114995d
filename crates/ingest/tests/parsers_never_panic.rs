//! No input makes a reader panic: random bytes, and valid files with random damage
//! (truncation, byte flips, inserted junk), go through every parser.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed step is a failed test
use std::path::Path;

use coseg_ingest::formats::{complementme, labels_txt, obj, off, ply, points, seg};
use proptest::prelude::*;

const VALID_OFF: &str = "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n";
const VALID_PLY: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
const VALID_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4 2\n";
const VALID_TXT: &str = "0 0 0 0 0 1 6\n1 0 0 0 0 1 7\n";
const VALID_LABELS: &str = "seat\n1\nback\n2\n";

fn damage(base: &[u8], cut: usize, flips: &[(usize, u8)], junk: &[u8]) -> Vec<u8> {
    let mut bytes = base[..cut.min(base.len())].to_vec();
    for &(at, b) in flips {
        if !bytes.is_empty() {
            let i = at % bytes.len();
            bytes[i] = b;
        }
    }
    let at = cut.min(bytes.len()) / 2;
    bytes.splice(at..at, junk.iter().copied());
    bytes
}

fn run_all_readers(dir: &Path, bytes: &[u8]) {
    for name in ["m.off", "m.ply", "m.obj", "m.seg", "m.pts", "m.txt", "m_labels.txt", "part_names.txt"] {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    // Each returns Ok or Err; reaching the end without a panic is the property.
    let _ = off::read_off(&dir.join("m.off"));
    let _ = ply::read_ply(&dir.join("m.ply"));
    let _ = obj::read_obj(&dir.join("m.obj"));
    let _ = seg::read_seg(&dir.join("m.seg"), 2, "faces");
    let _ = seg::read_part_names(&dir.join("part_names.txt"));
    let _ = points::read_pts(&dir.join("m.pts"));
    let _ = points::read_normal_txt(&dir.join("m.txt"));
    let _ = labels_txt::read_labels_txt(&dir.join("m_labels.txt"), 2);
    for name in [complementme::POINT_CLOUDS, complementme::POSITIONS, complementme::LABELS] {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    let _ = complementme::ComplementMe::open(dir);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let dir = tempfile::tempdir().unwrap();
        run_all_readers(dir.path(), &bytes);
    }

    #[test]
    fn damaged_valid_files(
        which in 0usize..5,
        cut in 0usize..200,
        flips in prop::collection::vec((any::<usize>(), any::<u8>()), 0..4),
        junk in prop::collection::vec(prop::sample::select(b" \n0123456789-.eE#nafiOFplyv/".to_vec()), 0..12),
    ) {
        let base = [VALID_OFF, VALID_PLY, VALID_OBJ, VALID_TXT, VALID_LABELS][which].as_bytes();
        let dir = tempfile::tempdir().unwrap();
        run_all_readers(dir.path(), &damage(base, cut, &flips, &junk));
    }
}

#[test]
fn binary_ply_with_huge_counts_is_an_error_not_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("big.ply");
    std::fs::write(&f, b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x00").unwrap();
    assert!(ply::read_ply(&f).is_err());
    let f = dir.path().join("big.off");
    std::fs::write(&f, b"OFF\n4000000000 4000000000 0\n0 0 0\n").unwrap();
    assert!(off::read_off(&f).unwrap_err().to_string().contains("big.off:3"));
}
