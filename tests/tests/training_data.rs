//! The training data never contains an image of the evaluation datasets.
//!
//! `train/fetch_textures.py` writes `train/texture_manifest.csv` (one row per source image of
//! the texture bank). Middlebury and KITTI images reach Debian in scikit-image
//! (`motorcycle_left/right.png`) and opencv-doc (`aloe*`, `tsukuba*`); none may be listed.

use std::path::PathBuf;

const FORBIDDEN: [&str; 8] = ["motorcycle", "aloe", "tsukuba", "middlebury", "kitti", "venus", "teddy", "cones"];

#[test]
fn texture_manifest_has_no_evaluation_image() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../train/texture_manifest.csv");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("package,file,tiles,licence"), "manifest header");
    let mut rows = 0;
    for line in lines {
        let file = line.split(',').nth(1).unwrap_or_else(|| panic!("malformed manifest row {line:?}"));
        let base = file.rsplit(['/', ':']).next().unwrap_or(file).to_ascii_lowercase();
        for bad in FORBIDDEN {
            assert!(!base.contains(bad), "evaluation image in the training textures: {file}");
        }
        rows += 1;
    }
    // the bank is photographic: hundreds of sources, not an empty or truncated list
    assert!(rows > 500, "only {rows} manifest rows");
}
