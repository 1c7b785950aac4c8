//! Error type for every file-facing module of host-sim (images, disparity
//! maps, scene lists, metrics on loaded data).
//!
//! Every variant names the file it concerns, so a message such as
//! `bad PFM header in data/x/disp.pfm: scale field is 0` can be printed as is.
//! In-memory checks (for example two maps of different sizes handed to the
//! metrics) use an empty path; the message then leaves the path out.

use std::fmt;
use std::path::{Path, PathBuf};

/// An I/O or decode failure, with the path it concerns.
#[derive(Debug)]
pub enum IoError {
    /// The file does not exist.
    Missing { path: PathBuf },
    /// The file exists but could not be read or written (permissions, disk...).
    Io { path: PathBuf, source: std::io::Error },
    /// The bytes are not a decodable image (not a PNG, corrupt PNG).
    NotImage { path: PathBuf, detail: String },
    /// A valid file whose kind is not handled (e.g. 3-channel PFM, RGB disparity PNG).
    Unsupported { path: PathBuf, detail: String },
    /// The PFM header could not be parsed.
    BadPfmHeader { path: PathBuf, detail: String },
    /// Fewer data bytes than the header promises.
    Truncated { path: PathBuf, expected: usize, got: usize },
    /// Two things that must have the same size do not.
    SizeMismatch {
        path: PathBuf,
        what: String,
        expected: (usize, usize),
        got: (usize, usize),
    },
    /// A CSV (scene list) line could not be parsed; `line` is 1-based.
    Csv { path: PathBuf, line: usize, detail: String },
    /// Encoding/writing an output file failed.
    Write { path: PathBuf, detail: String },
    /// An image above the pixel limit (`--max-pixels`), refused from its header.
    TooLarge { path: PathBuf, width: usize, height: usize, limit: usize },
}

impl IoError {
    /// The path the error concerns (empty for in-memory checks).
    pub fn path(&self) -> &Path {
        match self {
            IoError::Missing { path }
            | IoError::Io { path, .. }
            | IoError::NotImage { path, .. }
            | IoError::Unsupported { path, .. }
            | IoError::BadPfmHeader { path, .. }
            | IoError::Truncated { path, .. }
            | IoError::SizeMismatch { path, .. }
            | IoError::Csv { path, .. }
            | IoError::Write { path, .. }
            | IoError::TooLarge { path, .. } => path,
        }
    }

    /// Maps the error of writing `path`: a missing parent directory is said as such (not
    /// "missing file"); anything else is `Io`.
    pub fn from_write(path: &Path, e: std::io::Error) -> IoError {
        match path.parent().filter(|d| !d.as_os_str().is_empty()) {
            Some(dir) if e.kind() == std::io::ErrorKind::NotFound && !dir.is_dir() => {
                IoError::Write { path: path.to_path_buf(), detail: format!("directory {} does not exist", dir.display()) }
            }
            _ => IoError::Io { path: path.to_path_buf(), source: e },
        }
    }

    /// Maps a `std::io::Error` to `Missing` (not found) or `Io`.
    pub fn from_io(path: &Path, e: std::io::Error) -> IoError {
        if e.kind() == std::io::ErrorKind::NotFound {
            IoError::Missing { path: path.to_path_buf() }
        } else {
            IoError::Io { path: path.to_path_buf(), source: e }
        }
    }
}

/// ` in <path>` or nothing for an empty path.
struct In<'a>(&'a Path);

impl fmt::Display for In<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.as_os_str().is_empty() {
            Ok(())
        } else {
            write!(f, " in {}", self.0.display())
        }
    }
}

impl fmt::Display for IoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IoError::Missing { path } => write!(f, "missing file: {}", path.display()),
            IoError::Io { path, source } => {
                write!(f, "cannot access {}: {}", path.display(), source)
            }
            IoError::NotImage { path, detail } => {
                write!(f, "not an image / unreadable PNG: {}: {}", path.display(), detail)
            }
            IoError::Unsupported { path, detail } => {
                write!(f, "unsupported format{}: {}", In(path), detail)
            }
            IoError::BadPfmHeader { path, detail } => {
                write!(f, "bad PFM header{}: {}", In(path), detail)
            }
            IoError::Truncated { path, expected, got } => write!(
                f,
                "truncated data{}: expected {} bytes, got {}",
                In(path),
                expected,
                got
            ),
            IoError::SizeMismatch { path, what, expected, got } => write!(
                f,
                "size mismatch{}: {} is {}x{}, expected {}x{}",
                In(path),
                what,
                got.0,
                got.1,
                expected.0,
                expected.1
            ),
            IoError::Csv { path, line, detail } => {
                write!(f, "CSV parse error in {} line {}: {}", path.display(), line, detail)
            }
            IoError::Write { path, detail } => {
                write!(f, "cannot write {}: {}", path.display(), detail)
            }
            IoError::TooLarge { path, width, height, limit } => write!(
                f,
                "{}: {}x{} is {} pixels, above the limit of {} (raise it with --max-pixels)",
                path.display(),
                width,
                height,
                width.saturating_mul(*height),
                limit
            ),
        }
    }
}

impl std::error::Error for IoError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            IoError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_is_one_line_and_names_path() {
        let errs = vec![
            IoError::Missing { path: "a/b.png".into() },
            IoError::from_io(
                Path::new("x.pfm"),
                std::io::Error::new(std::io::ErrorKind::PermissionDenied, "denied"),
            ),
            IoError::NotImage { path: "c.png".into(), detail: "bad signature".into() },
            IoError::Unsupported { path: "d.pfm".into(), detail: "PF (3-channel)".into() },
            IoError::BadPfmHeader { path: "e.pfm".into(), detail: "no width".into() },
            IoError::Truncated { path: "f.pfm".into(), expected: 16, got: 3 },
            IoError::SizeMismatch {
                path: "g".into(),
                what: "right image".into(),
                expected: (4, 3),
                got: (5, 3),
            },
            IoError::Csv { path: "s.csv".into(), line: 7, detail: "bad width".into() },
            IoError::Write { path: "o.png".into(), detail: "disk full".into() },
            IoError::TooLarge { path: "big.png".into(), width: 8192, height: 8192, limit: 4 << 20 },
        ];
        for e in &errs {
            let s = e.to_string();
            assert!(!s.contains('\n'), "{s}");
            assert!(s.contains(e.path().to_str().unwrap()), "{s}");
        }
        assert!(matches!(
            IoError::from_io(Path::new("nope"), std::io::ErrorKind::NotFound.into()),
            IoError::Missing { .. }
        ));
        assert!(errs[7].to_string().contains("line 7"));
    }

    #[test]
    fn empty_path_is_left_out() {
        let e = IoError::SizeMismatch {
            path: PathBuf::new(),
            what: "prediction".into(),
            expected: (2, 2),
            got: (3, 2),
        };
        assert_eq!(e.to_string(), "size mismatch: prediction is 3x2, expected 2x2");
    }
}
