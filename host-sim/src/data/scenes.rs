//! The real-data scene list (`scenes.csv` in shared/data/stereo) and loading
//! one scene's rectified pair plus decoded left-view ground truth.
//!
//! Evaluation uses every valid GT pixel; the masks are not applied (that is how
//! the OpenCV SGBM reference figures in BASELINE-SGBM.md were computed). The
//! mask file name is kept in [`Scene::mask_file`] for later use.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::io::disparity::{read_pfm, read_png_disparity_bits, DispMap};
use crate::io::image::{read_image, Image};
use crate::io::error::IoError;

/// How the GT file is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GtFormat {
    /// 8-bit gray PNG, `d = v / divisor`, 0 = unknown.
    Png8,
    /// 16-bit gray PNG, `d = v / divisor`, 0 = unknown.
    Png16,
    /// `Pf` PFM, values in px (then divided by `gt_divisor`, which is 1), inf = unknown.
    Pfm,
}

/// One row of `scenes.csv`. File names are relative to `<root>/<dir>/`.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub dir: String,
    pub dataset: String,
    pub scene: String,
    pub width: usize,
    pub height: usize,
    pub gt_file: String,
    pub gt_format: GtFormat,
    pub gt_divisor: f32,
    /// Raw value that marks unknown GT: 0 for PNGs, `inf` for PFM.
    pub gt_invalid: f32,
    pub mask_file: Option<PathBuf>,
    pub mask_eval_value: Option<u8>,
    pub calib_file: Option<PathBuf>,
    pub disp_min: f32,
    pub disp_max: f32,
    pub gt_valid_fraction: f32,
}

impl Scene {
    /// `<root>/<dir>`.
    pub fn scene_dir(&self, root: &Path) -> PathBuf {
        root.join(&self.dir)
    }
    /// Full path of the evaluation mask, if the scene has one.
    pub fn mask_path(&self, root: &Path) -> Option<PathBuf> {
        self.mask_file.as_ref().map(|m| self.scene_dir(root).join(m))
    }
    /// Full path of `calib.txt`, if the scene has one.
    pub fn calib_path(&self, root: &Path) -> Option<PathBuf> {
        self.calib_file.as_ref().map(|m| self.scene_dir(root).join(m))
    }
}

/// A loaded scene: rectified pair (as stored, usually RGB) and left GT.
#[derive(Clone, Debug)]
pub struct SceneData {
    pub left: Image,
    pub right: Image,
    pub gt: DispMap,
}

const COLUMNS: [&str; 15] = [
    "dir",
    "dataset",
    "scene",
    "width",
    "height",
    "gt_file",
    "gt_format",
    "gt_divisor",
    "gt_invalid",
    "mask_file",
    "mask_eval_value",
    "calib_file",
    "disp_min",
    "disp_max",
    "gt_valid_fraction",
];

/// Reads `<dir>/scenes.csv`.
pub fn read_scenes(dir: &Path) -> Result<Vec<Scene>, IoError> {
    let path = dir.join("scenes.csv");
    let bytes = std::fs::read(&path).map_err(|e| IoError::from_io(&path, e))?;
    let text = String::from_utf8(bytes).map_err(|_| IoError::Csv {
        path: path.clone(),
        line: 0,
        detail: "file is not UTF-8".into(),
    })?;
    parse_scenes(&path, &text)
}

/// Parses scene-list text with the `csv` crate; columns are found by header name (any
/// order, extra columns ignored), fields are trimmed, blank lines skipped, quoted fields
/// allowed. Every error names its 1-based line. Two rows with the same `dir` are an error
/// (a scene must not count twice in a mean).
pub fn parse_scenes(path: &Path, text: &str) -> Result<Vec<Scene>, IoError> {
    let csv_err = |line: usize, detail: String| IoError::Csv { path: path.to_path_buf(), line, detail };
    let line_of = |e: &csv::Error| e.position().map_or(0, |p| p.line() as usize);
    let mut rdr = csv::ReaderBuilder::new().trim(csv::Trim::All).flexible(true).from_reader(text.as_bytes());
    let header = rdr.headers().map_err(|e| csv_err(line_of(&e).max(1), e.to_string()))?.clone();
    let hline = header.position().map_or(1, |p| p.line() as usize);
    if header.iter().all(|h| h.is_empty()) {
        return Err(csv_err(1, "empty file, no header".into()));
    }
    let names: Vec<&str> = header.iter().collect();
    let mut idx = HashMap::new();
    for c in COLUMNS {
        let i = names
            .iter()
            .position(|n| *n == c)
            .ok_or_else(|| csv_err(hline, format!("header lacks column {c:?}")))?;
        idx.insert(c, i);
    }
    let mut out: Vec<Scene> = Vec::new();
    let mut first_line: HashMap<String, usize> = HashMap::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| csv_err(line_of(&e), e.to_string()))?;
        let ln = rec.position().map_or(0, |p| p.line() as usize);
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        if rec.len() != names.len() {
            return Err(csv_err(ln, format!("{} fields, header has {}", rec.len(), names.len())));
        }
        let f: Vec<&str> = rec.iter().collect();
        let get = |c: &str| f[idx[c]];
        let num = |c: &str| -> Result<f32, IoError> {
            get(c).parse::<f32>().map_err(|_| csv_err(ln, format!("{c} = {:?} is not a number", get(c))))
        };
        let int = |c: &str| -> Result<usize, IoError> {
            get(c)
                .parse::<usize>()
                .map_err(|_| csv_err(ln, format!("{c} = {:?} is not an integer", get(c))))
        };
        let opt_path = |c: &str| Some(get(c)).filter(|s| !s.is_empty()).map(PathBuf::from);
        let gt_format = match get("gt_format") {
            "png8" => GtFormat::Png8,
            "png16" => GtFormat::Png16,
            "pfm" => GtFormat::Pfm,
            other => return Err(csv_err(ln, format!("gt_format {other:?} is not png8|png16|pfm"))),
        };
        let mask_eval_value = match get("mask_eval_value") {
            "" => None,
            s => Some(s.parse::<u8>().map_err(|_| csv_err(ln, format!("mask_eval_value {s:?} is not 0..255")))?),
        };
        let dir = get("dir");
        if dir.is_empty() || dir.contains("..") {
            return Err(csv_err(ln, format!("bad scene dir {dir:?}")));
        }
        let gt_divisor = num("gt_divisor")?;
        if !(gt_divisor.is_finite() && gt_divisor > 0.0) {
            return Err(csv_err(ln, format!("gt_divisor {gt_divisor} must be > 0")));
        }
        let s = Scene {
            dir: dir.to_string(),
            dataset: get("dataset").to_string(),
            scene: get("scene").to_string(),
            width: int("width")?,
            height: int("height")?,
            gt_file: get("gt_file").to_string(),
            gt_format,
            gt_divisor,
            gt_invalid: num("gt_invalid")?,
            mask_file: opt_path("mask_file"),
            mask_eval_value,
            calib_file: opt_path("calib_file"),
            disp_min: num("disp_min")?,
            disp_max: num("disp_max")?,
            gt_valid_fraction: num("gt_valid_fraction")?,
        };
        if s.gt_file.is_empty() {
            return Err(csv_err(ln, "empty gt_file".into()));
        }
        if let Some(first) = first_line.insert(s.dir.clone(), ln) {
            return Err(csv_err(ln, format!("scene {:?} is listed twice (first on line {first})", s.dir)));
        }
        out.push(s);
    }
    Ok(out)
}

fn check_size(path: &Path, what: &str, s: &Scene, got: (usize, usize)) -> Result<(), IoError> {
    if got != (s.width, s.height) {
        return Err(IoError::SizeMismatch {
            path: path.to_path_buf(),
            what: what.to_string(),
            expected: (s.width, s.height),
            got,
        });
    }
    Ok(())
}

/// Loads `left.png`, `right.png` and the decoded GT of one scene; all three
/// must have the size given in the scene list.
pub fn load_scene(dir: &Path, s: &Scene) -> Result<SceneData, IoError> {
    let sd = s.scene_dir(dir);
    let (lp, rp, gp) = (sd.join("left.png"), sd.join("right.png"), sd.join(&s.gt_file));
    let left = read_image(&lp)?;
    check_size(&lp, "left image", s, (left.width, left.height))?;
    let right = read_image(&rp)?;
    check_size(&rp, "right image", s, (right.width, right.height))?;
    let gt = match s.gt_format {
        GtFormat::Png8 => read_png_disparity_bits(&gp, s.gt_divisor, Some(8))?,
        GtFormat::Png16 => read_png_disparity_bits(&gp, s.gt_divisor, Some(16))?,
        GtFormat::Pfm => {
            let mut d = read_pfm(&gp)?;
            if s.gt_divisor != 1.0 {
                d.data.iter_mut().for_each(|v| *v /= s.gt_divisor);
            }
            d
        }
    };
    check_size(&gp, "ground truth", s, (gt.width, gt.height))?;
    Ok(SceneData { left, right, gt })
}

/// Where the real data lives: `$URS_DATA` if set, else
/// `<host-sim>/../../shared/data/stereo`. `None` if that is not a directory.
pub fn default_data_dir() -> Option<PathBuf> {
    let p = match std::env::var_os("URS_DATA") {
        Some(v) if !v.is_empty() => PathBuf::from(v),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/stereo"),
    };
    p.is_dir().then_some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HDR: &str = "dir,dataset,scene,width,height,gt_file,gt_format,gt_divisor,gt_invalid,mask_file,mask_eval_value,calib_file,disp_min,disp_max,gt_valid_fraction";

    #[test]
    fn parses_rows() {
        let text = format!(
            "{HDR}\r\na,m2001,t,384,288,disp.png,png8,16,0,mask_nonocc.png,255,,5.00,14.00,0.793\n\n\
             b,m2014,ad,718,496,disp.pfm,pfm,1,inf,,,calib.txt,9.46,63.04,0.997\n"
        );
        let s = parse_scenes(Path::new("s.csv"), &text).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].gt_format, GtFormat::Png8);
        assert_eq!(s[0].gt_divisor, 16.0);
        assert_eq!(s[0].mask_file, Some(PathBuf::from("mask_nonocc.png")));
        assert_eq!(s[0].mask_eval_value, Some(255));
        assert_eq!(s[0].calib_file, None);
        assert_eq!(s[1].gt_invalid, f32::INFINITY);
        assert_eq!(s[1].mask_file, None);
        assert_eq!(s[1].calib_path(Path::new("/r")), Some(PathBuf::from("/r/b/calib.txt")));
        assert_eq!((s[1].width, s[1].height), (718, 496));
    }

    #[test]
    fn csv_errors_carry_line_numbers() {
        let p = Path::new("s.csv");
        let bad_fmt = format!("{HDR}\na,d,s,1,1,g,tiff,1,0,,,,0,1,1\n");
        match parse_scenes(p, &bad_fmt) {
            Err(IoError::Csv { line: 2, .. }) => {}
            e => panic!("{e:?}"),
        }
        let bad_w = format!("{HDR}\na,d,s,1,1,g,pfm,1,inf,,,,0,1,1\nb,d,s,x,1,g,pfm,1,inf,,,,0,1,1\n");
        match parse_scenes(p, &bad_w) {
            Err(IoError::Csv { line: 3, detail, .. }) => assert!(detail.contains("width")),
            e => panic!("{e:?}"),
        }
        assert!(matches!(
            parse_scenes(p, &format!("{HDR}\na,b\n")),
            Err(IoError::Csv { line: 2, .. })
        ));
        assert!(matches!(parse_scenes(p, "dir,dataset\n"), Err(IoError::Csv { line: 1, .. })));
        let dup = format!("{HDR}\na,d,s,1,1,g,pfm,1,inf,,,,0,1,1\nb,d,s,1,1,g,pfm,1,inf,,,,0,1,1\na,d,s,1,1,g,pfm,1,inf,,,,0,1,1\n");
        match parse_scenes(p, &dup) {
            Err(e @ IoError::Csv { line: 4, .. }) => assert!(e.to_string().contains("listed twice (first on line 2)"), "{e}"),
            e => panic!("{e:?}"),
        }
        // Quoted fields are CSV, not an error.
        let quoted = format!("{HDR}\n\"a\",d,\"s, t\",1,1,g,pfm,1,inf,,,,0,1,1\n");
        assert_eq!(parse_scenes(p, &quoted).unwrap()[0].scene, "s, t");
        assert!(matches!(parse_scenes(p, ""), Err(IoError::Csv { .. })));
        assert!(matches!(read_scenes(Path::new("/nonexistent-dir")), Err(IoError::Missing { .. })));
    }

    #[test]
    fn size_mismatch_is_typed() {
        let d = crate::io::image::tests::scratch("scene-size");
        let sd = d.join("s");
        std::fs::create_dir_all(&sd).unwrap();
        let img = Image { width: 2, height: 2, channels: 1, data: vec![1; 4] };
        crate::io::image::write_png(&sd.join("left.png"), &img).unwrap();
        crate::io::image::write_png(&sd.join("right.png"), &img.pad_replicate(3, 2)).unwrap();
        crate::io::image::write_png(&sd.join("disp.png"), &img).unwrap();
        std::fs::write(d.join("scenes.csv"), format!("{HDR}\ns,x,y,2,2,disp.png,png8,1,0,,,,1,1,1\n")).unwrap();
        let scenes = read_scenes(&d).unwrap();
        match load_scene(&d, &scenes[0]) {
            Err(IoError::SizeMismatch { expected: (2, 2), got: (3, 2), what, .. }) => {
                assert_eq!(what, "right image")
            }
            e => panic!("{e:?}"),
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    /// Reads every real scene and checks sizes and the decoded GT range.
    #[test]
    fn real_scenes_decode_to_documented_ranges() {
        let Some(root) = default_data_dir() else {
            eprintln!("note: stereo data not found (set URS_DATA); skipping real-scene check");
            return;
        };
        let scenes = read_scenes(&root).unwrap();
        assert!(!scenes.is_empty());
        for s in &scenes {
            let d = load_scene(&root, s).unwrap_or_else(|e| panic!("{}: {e}", s.dir));
            assert_eq!((d.left.width, d.left.height), (s.width, s.height), "{}", s.dir);
            assert_eq!((d.right.width, d.right.height), (s.width, s.height), "{}", s.dir);
            assert_eq!((d.gt.width, d.gt.height), (s.width, s.height), "{}", s.dir);
            let (lo, hi) = d.gt.finite_range().unwrap();
            assert!((lo - s.disp_min).abs() <= 0.01, "{}: min {lo} vs {}", s.dir, s.disp_min);
            assert!((hi - s.disp_max).abs() <= 0.01, "{}: max {hi} vs {}", s.dir, s.disp_max);
            let valid = d.gt.data.iter().filter(|v| v.is_finite()).count() as f32 / d.gt.data.len() as f32;
            assert!((valid - s.gt_valid_fraction).abs() <= 0.001, "{}: valid {valid}", s.dir);
        }
    }
}
