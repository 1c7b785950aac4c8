//! Dense float disparity maps (`NaN` = invalid/unknown) and their file forms:
//! PFM (Middlebury 2014), 8/16-bit PNG with a divisor (Middlebury 2001-2006,
//! KITTI), and KITTI 16-bit PNG output.
//!
//! PFM rules (see shared/data/stereo/SOURCES.md): only `Pf` (one channel) is
//! read; the scale field's **sign** selects the byte order (negative = little
//! endian) and its magnitude is ignored (MiddEval3 files carry -1/255 there and
//! hold disparities in px); rows are stored bottom-to-top; `±inf` and `NaN`
//! mean unknown and decode to `NaN`.

use std::path::Path;

use crate::io::image::map_image_err;
use crate::io::error::IoError;

/// Row-major disparity map, values in pixels, `f32::NAN` = invalid.
#[derive(Clone, Debug, PartialEq)]
pub struct DispMap {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl DispMap {
    /// A map filled with `v`.
    pub fn filled(width: usize, height: usize, v: f32) -> DispMap {
        DispMap { width, height, data: vec![v; width * height] }
    }

    /// Value at (x, y).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// The top-left `w`×`h` part (clamped to this map's size).
    pub fn crop(&self, w: usize, h: usize) -> DispMap {
        let (w, h) = (w.min(self.width), h.min(self.height));
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            data.extend_from_slice(&self.data[y * self.width..y * self.width + w]);
        }
        DispMap { width: w, height: h, data }
    }

    /// Bilinear resampling to `w`×`h` (pixel-centre aligned, edges clamped),
    /// with every value multiplied by `w / self.width` so disparities stay in
    /// pixels of the new resolution. Invalid (`NaN`) neighbours are left out
    /// and the remaining weights renormalised; an output pixel whose four
    /// neighbours are all invalid is `NaN`.
    pub fn resize_bilinear_scaled(&self, w: usize, h: usize) -> DispMap {
        let mut out = DispMap::filled(w, h, f32::NAN);
        if self.width == 0 || self.height == 0 || w == 0 || h == 0 {
            return out;
        }
        let sx = self.width as f64 / w as f64;
        let sy = self.height as f64 / h as f64;
        let k = (w as f64 / self.width as f64) as f32;
        let coord = |o: usize, s: f64, n: usize| -> (usize, usize, f32) {
            let p = ((o as f64 + 0.5) * s - 0.5).clamp(0.0, (n - 1) as f64);
            let i0 = p.floor() as usize;
            let i1 = (i0 + 1).min(n - 1);
            (i0, i1, (p - i0 as f64) as f32)
        };
        for oy in 0..h {
            let (y0, y1, fy) = coord(oy, sy, self.height);
            for ox in 0..w {
                let (x0, x1, fx) = coord(ox, sx, self.width);
                let taps = [
                    (self.at(x0, y0), (1.0 - fx) * (1.0 - fy)),
                    (self.at(x1, y0), fx * (1.0 - fy)),
                    (self.at(x0, y1), (1.0 - fx) * fy),
                    (self.at(x1, y1), fx * fy),
                ];
                let (mut s, mut ws) = (0f32, 0f32);
                for (v, wt) in taps {
                    if v.is_finite() && wt > 0.0 {
                        s += v * wt;
                        ws += wt;
                    }
                }
                if ws > 1e-6 {
                    out.data[oy * w + ox] = s / ws * k;
                }
            }
        }
        out
    }

    /// (min, max) over finite values, `None` if there are none.
    pub fn finite_range(&self) -> Option<(f32, f32)> {
        let mut r: Option<(f32, f32)> = None;
        for &v in self.data.iter().filter(|v| v.is_finite()) {
            r = Some(match r {
                None => (v, v),
                Some((a, b)) => (a.min(v), b.max(v)),
            });
        }
        r
    }
}

fn bad_header(path: &Path, detail: impl Into<String>) -> IoError {
    IoError::BadPfmHeader { path: path.to_path_buf(), detail: detail.into() }
}

/// Reads a single-channel `Pf` PFM file (see the module notes).
pub fn read_pfm(path: &Path) -> Result<DispMap, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::from_io(path, e))?;
    parse_pfm(path, &bytes)
}

fn parse_pfm(path: &Path, b: &[u8]) -> Result<DispMap, IoError> {
    // Header: three whitespace-separated tokens after the magic, then exactly
    // one whitespace byte before the data ("\r\n" also accepted).
    let mut pos = 0usize;
    let token = |pos: &mut usize, what: &str| -> Result<String, IoError> {
        while *pos < b.len() && b[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        let start = *pos;
        while *pos < b.len() && !b[*pos].is_ascii_whitespace() && *pos - start < 64 {
            *pos += 1;
        }
        if start == *pos {
            return Err(bad_header(path, format!("missing {what}")));
        }
        std::str::from_utf8(&b[start..*pos])
            .map(str::to_owned)
            .map_err(|_| bad_header(path, format!("{what} is not text")))
    };
    let magic = token(&mut pos, "magic")?;
    match magic.as_str() {
        "Pf" => {}
        "PF" => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                detail: "3-channel PFM (PF) is not a disparity map; only Pf is read".into(),
            })
        }
        m => return Err(bad_header(path, format!("magic is {m:?}, expected \"Pf\""))),
    }
    let width: usize = token(&mut pos, "width")?
        .parse()
        .map_err(|_| bad_header(path, "width is not an integer"))?;
    let height: usize = token(&mut pos, "height")?
        .parse()
        .map_err(|_| bad_header(path, "height is not an integer"))?;
    let scale: f32 = token(&mut pos, "scale")?
        .parse()
        .map_err(|_| bad_header(path, "scale is not a number"))?;
    if width == 0 || height == 0 {
        return Err(bad_header(path, format!("size {width}x{height}")));
    }
    if !scale.is_finite() || scale == 0.0 {
        return Err(bad_header(path, format!("scale field is {scale}, must be non-zero")));
    }
    let little = scale < 0.0;
    let expected = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(4))
        .ok_or_else(|| bad_header(path, format!("size {width}x{height} too large")))?;
    // One whitespace byte ends the header.
    if pos >= b.len() || !b[pos].is_ascii_whitespace() {
        return Err(IoError::Truncated { path: path.to_path_buf(), expected, got: 0 });
    }
    if b[pos] == b'\r' && b.get(pos + 1) == Some(&b'\n') && b.len() - (pos + 2) >= expected {
        pos += 1;
    }
    pos += 1;
    let payload = &b[pos..];
    if payload.len() < expected {
        return Err(IoError::Truncated { path: path.to_path_buf(), expected, got: payload.len() });
    }
    let mut data = vec![f32::NAN; width * height];
    for (file_row, chunk) in payload[..expected].chunks_exact(width * 4).enumerate() {
        let y = height - 1 - file_row;
        for (x, v) in chunk.chunks_exact(4).enumerate() {
            let raw = [v[0], v[1], v[2], v[3]];
            let f = if little { f32::from_le_bytes(raw) } else { f32::from_be_bytes(raw) };
            data[y * width + x] = if f.is_finite() { f } else { f32::NAN };
        }
    }
    Ok(DispMap { width, height, data })
}

/// Writes a `Pf` PFM: little-endian, scale `-1.0`, rows bottom-to-top, and
/// invalid (`NaN`) values stored as `+inf` (the Middlebury convention).
pub fn write_pfm(path: &Path, d: &DispMap) -> Result<(), IoError> {
    check_len(path, d)?;
    let mut out = format!("Pf\n{} {}\n-1.0\n", d.width, d.height).into_bytes();
    out.reserve(d.data.len() * 4);
    for y in (0..d.height).rev() {
        for &v in &d.data[y * d.width..(y + 1) * d.width] {
            let v = if v.is_nan() { f32::INFINITY } else { v };
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, out).map_err(|e| IoError::from_write(path, e))
}

fn check_len(path: &Path, d: &DispMap) -> Result<(), IoError> {
    if d.data.len() != d.width * d.height {
        return Err(IoError::SizeMismatch {
            path: path.to_path_buf(),
            what: format!("disparity buffer of {} values", d.data.len()),
            expected: (d.width, d.height),
            got: (d.data.len() / d.height.max(1), d.height),
        });
    }
    Ok(())
}

/// Reads an 8- or 16-bit gray PNG disparity: `d = v / divisor`, `v == 0` is
/// invalid (`NaN`). Other PNG colour types are `Unsupported`; so is a divisor
/// that is not finite and positive.
pub fn read_png_disparity(path: &Path, divisor: f32) -> Result<DispMap, IoError> {
    read_png_disparity_bits(path, divisor, None)
}

/// [`read_png_disparity`] that also requires a gray PNG of exactly `bits` bits per sample
/// (the scene list's `png8` / `png16`): an 8-bit file where a 16-bit KITTI map is expected
/// would otherwise decode to disparities 256× too small, silently.
pub fn read_png_disparity_bits(path: &Path, divisor: f32, bits: Option<u8>) -> Result<DispMap, IoError> {
    if !(divisor.is_finite() && divisor > 0.0) {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            detail: format!("disparity divisor {divisor} must be finite and > 0"),
        });
    }
    let bytes = std::fs::read(path).map_err(|e| IoError::from_io(path, e))?;
    let header = crate::io::image::png_header(path, &bytes)?;
    if let (Some(want), Some(h)) = (bits, header) {
        if h.bit_depth != want || h.color_type != 0 {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                detail: format!(
                    "disparity PNG must be {want}-bit gray here, found {}-bit colour type {}",
                    h.bit_depth, h.color_type
                ),
            });
        }
    }
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| map_image_err(path, e))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let conv = |v: u32| if v == 0 { f32::NAN } else { v as f32 / divisor };
    let data: Vec<f32> = match img {
        image::DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(|v| conv(v as u32)).collect(),
        image::DynamicImage::ImageLuma16(b) => b.into_raw().into_iter().map(|v| conv(v as u32)).collect(),
        other => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                detail: format!("disparity PNG must be 8/16-bit gray, found {:?}", other.color()),
            })
        }
    };
    Ok(DispMap { width, height, data })
}

/// Writes the KITTI 16-bit encoding: `round(d * 256)` clamped to 1..=65535;
/// invalid (non-finite) and negative values become 0 ("no disparity").
pub fn write_kitti_png(path: &Path, d: &DispMap) -> Result<(), IoError> {
    check_len(path, d)?;
    if d.width == 0 || d.height == 0 || d.width > u32::MAX as usize || d.height > u32::MAX as usize {
        return Err(IoError::Write {
            path: path.to_path_buf(),
            detail: format!("cannot encode a {}x{} PNG", d.width, d.height),
        });
    }
    let raw: Vec<u16> = d.data.iter().map(|&v| kitti_encode(v)).collect();
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(d.width as u32, d.height as u32, raw)
        .ok_or_else(|| IoError::Write { path: path.to_path_buf(), detail: "buffer size".into() })?;
    buf.save_with_format(path, image::ImageFormat::Png).map_err(|e| match e {
        image::ImageError::IoError(io) => IoError::from_write(path, io),
        other => IoError::Write { path: path.to_path_buf(), detail: other.to_string() },
    })
}

/// One KITTI PNG sample for disparity `v`.
pub fn kitti_encode(v: f32) -> u16 {
    if !v.is_finite() || v < 0.0 {
        0
    } else {
        (v as f64 * 256.0).round().clamp(1.0, 65535.0) as u16
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::image::tests::scratch;

    fn pfm_bytes(header: &str, vals: &[f32], le: bool) -> Vec<u8> {
        let mut b = header.as_bytes().to_vec();
        for v in vals {
            b.extend_from_slice(&if le { v.to_le_bytes() } else { v.to_be_bytes() });
        }
        b
    }

    #[test]
    fn pfm_sign_only_scale_and_bottom_to_top() {
        let p = Path::new("mem.pfm");
        // File rows: bottom row first. 2x2: file = [b0 b1 | t0 t1].
        let b = pfm_bytes("Pf\n2 2\n-0.003922\n", &[3.0, 4.0, 1.5, f32::INFINITY], true);
        let d = parse_pfm(p, &b).unwrap();
        assert_eq!((d.width, d.height), (2, 2));
        assert_eq!(d.data[0], 1.5); // top-left, NOT multiplied by 0.003922
        assert!(d.data[1].is_nan()); // +inf -> NaN
        assert_eq!(&d.data[2..], &[3.0, 4.0]);
        // Positive scale = big endian.
        let b = pfm_bytes("Pf 1 1 1.0\n", &[42.25], false);
        assert_eq!(parse_pfm(p, &b).unwrap().data, vec![42.25]);
        // CRLF header.
        let b = pfm_bytes("Pf\r\n1 1\r\n-1\r\n", &[7.0], true);
        assert_eq!(parse_pfm(p, &b).unwrap().data, vec![7.0]);
    }

    #[test]
    fn pfm_errors() {
        let p = Path::new("mem.pfm");
        let e = parse_pfm(p, &pfm_bytes("PF\n1 1\n-1\n", &[1.0, 2.0, 3.0], true));
        assert!(matches!(e, Err(IoError::Unsupported { .. })));
        assert!(matches!(parse_pfm(p, b"P6\n1 1\n255\n"), Err(IoError::BadPfmHeader { .. })));
        assert!(matches!(parse_pfm(p, b"Pf\nx 1\n-1\n"), Err(IoError::BadPfmHeader { .. })));
        assert!(matches!(parse_pfm(p, b"Pf\n1 1\n0\n1234"), Err(IoError::BadPfmHeader { .. })));
        assert!(matches!(parse_pfm(p, b"Pf\n1 1\n"), Err(IoError::BadPfmHeader { .. })));
        assert!(matches!(parse_pfm(p, b""), Err(IoError::BadPfmHeader { .. })));
        assert!(matches!(
            parse_pfm(p, b"Pf\n99999999999 99999999999\n-1\n"),
            Err(IoError::BadPfmHeader { .. })
        ));
        let e = parse_pfm(p, &pfm_bytes("Pf\n2 2\n-1\n", &[1.0, 2.0, 3.0], true));
        assert!(matches!(e, Err(IoError::Truncated { expected: 16, got: 12, .. })));
        assert!(matches!(read_pfm(Path::new("/nonexistent/x.pfm")), Err(IoError::Missing { .. })));
    }

    #[test]
    fn pfm_roundtrip() {
        let dir = scratch("pfm");
        let d = DispMap { width: 3, height: 2, data: vec![0.5, f32::NAN, 2.0, -1.0, 100.25, 7.0] };
        let f = dir.join("a.pfm");
        write_pfm(&f, &d).unwrap();
        let bytes = std::fs::read(&f).unwrap();
        assert!(bytes.starts_with(b"Pf\n3 2\n-1.0\n"));
        // First stored row is the bottom image row.
        assert_eq!(&bytes[12..16], &(-1.0f32).to_le_bytes());
        let r = read_pfm(&f).unwrap();
        assert_eq!((r.width, r.height), (3, 2));
        for (a, b) in r.data.iter().zip(&d.data) {
            assert!(a == b || (a.is_nan() && b.is_nan()));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn png_disparity_and_kitti_roundtrip() {
        let dir = scratch("pngdisp");
        // 8-bit with divisor 4.
        image::save_buffer_with_format(
            dir.join("d8.png"),
            &[0, 4, 10, 255],
            2,
            2,
            image::ExtendedColorType::L8,
            image::ImageFormat::Png,
        )
        .unwrap();
        let d = read_png_disparity(&dir.join("d8.png"), 4.0).unwrap();
        assert!(d.data[0].is_nan());
        assert_eq!(&d.data[1..], &[1.0, 2.5, 63.75]);
        // KITTI write then read back with divisor 256.
        let m = DispMap {
            width: 3,
            height: 2,
            data: vec![1.0, f32::NAN, -2.0, 0.0, 300.0, 12.3456],
        };
        write_kitti_png(&dir.join("k.png"), &m).unwrap();
        let r = read_png_disparity(&dir.join("k.png"), 256.0).unwrap();
        assert_eq!(r.data[0], 1.0);
        assert!(r.data[1].is_nan() && r.data[2].is_nan());
        assert_eq!(r.data[3], 1.0 / 256.0); // 0 clamps to 1
        assert_eq!(r.data[4], 65535.0 / 256.0); // 76800 clamps to 65535
        assert_eq!(r.data[5], (12.3456f64 * 256.0).round() as f32 / 256.0);
        assert_eq!(kitti_encode(f32::INFINITY), 0);
        // RGB PNG is not a disparity map; bad divisor refused.
        image::save_buffer_with_format(
            dir.join("rgb.png"),
            &[1, 2, 3],
            1,
            1,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .unwrap();
        assert!(matches!(read_png_disparity(&dir.join("rgb.png"), 1.0), Err(IoError::Unsupported { .. })));
        assert!(matches!(read_png_disparity(&dir.join("d8.png"), 0.0), Err(IoError::Unsupported { .. })));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn crop_and_resize() {
        let d = DispMap { width: 3, height: 2, data: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0] };
        assert_eq!(d.crop(2, 1).data, vec![1.0, 2.0]);
        assert_eq!(d.crop(9, 9), d);
        // Constant map upscaled 2x: values doubled.
        let c = DispMap::filled(4, 4, 10.0).resize_bilinear_scaled(8, 8);
        assert!(c.data.iter().all(|&v| (v - 20.0).abs() < 1e-5));
        // Ramp d = x downscaled 2x: out pixel centre maps to src x = 2*ox + 0.5.
        let ramp = DispMap { width: 8, height: 1, data: (0..8).map(|x| x as f32).collect() };
        let r = ramp.resize_bilinear_scaled(4, 1);
        for (ox, v) in r.data.iter().enumerate() {
            assert!((v - (2.0 * ox as f32 + 0.5) * 0.5).abs() < 1e-5, "{ox} {v}");
        }
        // NaN neighbours are skipped; all-NaN stays NaN.
        let s = DispMap { width: 2, height: 1, data: vec![f32::NAN, 8.0] };
        let u = s.resize_bilinear_scaled(4, 1);
        assert!(u.data[0].is_nan());
        assert!((u.data[1] - 16.0).abs() < 1e-5 && (u.data[3] - 16.0).abs() < 1e-5);
        assert_eq!(d.finite_range(), Some((1.0, 6.0)));
    }
}
