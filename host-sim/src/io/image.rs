//! 8-bit images (gray or RGB, interleaved HWC) and PNG read/write.
//!
//! Reading accepts every PNG colour type: gray, gray+alpha, RGB, RGBA and
//! palette, at any bit depth. Palettes and low bit depths are expanded, alpha
//! is dropped, and 16-bit samples keep their high byte. Gray(+alpha) files give
//! a 1-channel image, everything else a 3-channel one.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::io::error::IoError;

/// An 8-bit image, `channels` is 1 (gray) or 3 (RGB), `data` is row-major HWC.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

/// Default limit on the pixels of any image host-sim decodes (images, PNG ground truth):
/// 4 Mpx (2048 × 2048). The f32 reference needs about 0.5 KiB per pixel, so a frame at the
/// limit stays near 2 GB; `--max-pixels` raises (or lowers) it.
pub const DEFAULT_MAX_PIXELS: usize = 4 << 20;

static MAX_PIXELS: AtomicUsize = AtomicUsize::new(DEFAULT_MAX_PIXELS);

/// Sets the process-wide pixel limit (the CLI's `--max-pixels`).
pub fn set_max_pixels(n: usize) {
    MAX_PIXELS.store(n, Ordering::Relaxed);
}

/// The pixel limit in force.
pub fn max_pixels() -> usize {
    MAX_PIXELS.load(Ordering::Relaxed)
}

/// What a PNG's IHDR says, read before anything is decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PngHeader {
    pub width: usize,
    pub height: usize,
    pub bit_depth: u8,
    /// PNG colour type: 0 gray, 2 RGB, 3 palette, 4 gray+alpha, 6 RGBA.
    pub color_type: u8,
}

/// Parses the IHDR of PNG `bytes` (`None` when they do not start with a PNG signature
/// and an IHDR chunk) and refuses a frame above [`max_pixels`] before it is decoded.
pub fn png_header(path: &Path, bytes: &[u8]) -> Result<Option<PngHeader>, IoError> {
    const SIG: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    if bytes.len() < 33 || bytes[..8] != SIG || &bytes[12..16] != b"IHDR" {
        return Ok(None);
    }
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]) as usize;
    let h = PngHeader { width: be(16), height: be(20), bit_depth: bytes[24], color_type: bytes[25] };
    let limit = max_pixels();
    if h.width.saturating_mul(h.height) > limit {
        return Err(IoError::TooLarge { path: path.to_path_buf(), width: h.width, height: h.height, limit });
    }
    Ok(Some(h))
}

/// A palette PNG whose pixels index past its palette is corrupt (decoders fill such
/// pixels with black silently): decode the raw indices and check them.
fn check_palette_indices(path: &Path, bytes: &[u8], h: &PngHeader) -> Result<(), IoError> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(|e| IoError::NotImage { path: path.to_path_buf(), detail: e.to_string() })?;
    let entries = reader.info().palette.as_ref().map_or(0, |p| p.len() / 3);
    let bits = h.bit_depth as usize;
    if entries >= (1usize << bits.min(8)) {
        return Ok(());
    }
    let size = reader.output_buffer_size().ok_or_else(|| IoError::TooLarge { path: path.to_path_buf(), width: h.width, height: h.height, limit: max_pixels() })?;
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf).map_err(|e| IoError::NotImage { path: path.to_path_buf(), detail: e.to_string() })?;
    let per_byte = 8 / bits.clamp(1, 8);
    for row in buf.chunks(info.line_size).take(h.height) {
        for x in 0..h.width {
            let byte = row[x / per_byte];
            let shift = 8 - bits * (x % per_byte + 1);
            let idx = ((byte >> shift) as usize) & ((1usize << bits) - 1);
            if idx >= entries {
                return Err(IoError::Unsupported {
                    path: path.to_path_buf(),
                    detail: format!("palette index {idx} at x = {x} is past the palette's {entries} entries (corrupt PNG)"),
                });
            }
        }
    }
    Ok(())
}

/// Reads a PNG file into an 8-bit gray or RGB [`Image`]. Frames above [`max_pixels`] are
/// refused from the header, before decoding.
pub fn read_image(path: &Path) -> Result<Image, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::from_io(path, e))?;
    if let Some(h) = png_header(path, &bytes)? {
        if h.color_type == 3 {
            check_palette_indices(path, &bytes, &h)?;
        }
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(&bytes))
        .with_guessed_format()
        .map_err(|e| IoError::from_io(path, e))?;
    match reader.format() {
        Some(image::ImageFormat::Png) => {}
        Some(f) => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                detail: format!("{f:?} images are not supported, only PNG"),
            })
        }
        None => {
            return Err(IoError::NotImage {
                path: path.to_path_buf(),
                detail: "no PNG signature".into(),
            })
        }
    }
    let img = reader.decode().map_err(|e| map_image_err(path, e))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    use image::DynamicImage as D;
    let (channels, data): (usize, Vec<u8>) = match img {
        D::ImageLuma8(b) => (1, b.into_raw()),
        D::ImageLumaA8(b) => (1, b.into_raw().chunks_exact(2).map(|p| p[0]).collect()),
        D::ImageRgb8(b) => (3, b.into_raw()),
        D::ImageRgba8(b) => (
            3,
            b.into_raw().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        ),
        D::ImageLuma16(b) => (1, b.into_raw().iter().map(|&v| (v >> 8) as u8).collect()),
        D::ImageLumaA16(b) => (
            1,
            b.into_raw().chunks_exact(2).map(|p| (p[0] >> 8) as u8).collect(),
        ),
        D::ImageRgb16(b) => (3, b.into_raw().iter().map(|&v| (v >> 8) as u8).collect()),
        D::ImageRgba16(b) => (
            3,
            b.into_raw()
                .chunks_exact(4)
                .flat_map(|p| [(p[0] >> 8) as u8, (p[1] >> 8) as u8, (p[2] >> 8) as u8])
                .collect(),
        ),
        other => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                detail: format!("PNG colour type {:?}", other.color()),
            })
        }
    };
    if data.len() != w * h * channels {
        return Err(IoError::Truncated {
            path: path.to_path_buf(),
            expected: w * h * channels,
            got: data.len(),
        });
    }
    Ok(Image { width: w, height: h, channels, data })
}

/// Maps an `image` crate error to [`IoError`].
pub(crate) fn map_image_err(path: &Path, e: image::ImageError) -> IoError {
    use image::ImageError as E;
    match e {
        E::IoError(io) => {
            if io.kind() == std::io::ErrorKind::UnexpectedEof {
                IoError::NotImage { path: path.to_path_buf(), detail: format!("truncated: {io}") }
            } else {
                IoError::from_io(path, io)
            }
        }
        E::Unsupported(u) => IoError::Unsupported { path: path.to_path_buf(), detail: u.to_string() },
        E::Limits(l) => IoError::Unsupported { path: path.to_path_buf(), detail: l.to_string() },
        other => IoError::NotImage { path: path.to_path_buf(), detail: other.to_string() },
    }
}

/// Writes a 1-channel image as 8-bit gray PNG, a 3-channel one as RGB PNG.
pub fn write_png(path: &Path, img: &Image) -> Result<(), IoError> {
    let color = match img.channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        c => {
            return Err(IoError::Unsupported {
                path: path.to_path_buf(),
                detail: format!("cannot write a {c}-channel image (1 or 3 only)"),
            })
        }
    };
    if img.data.len() != img.width * img.height * img.channels {
        return Err(IoError::SizeMismatch {
            path: path.to_path_buf(),
            what: format!("image buffer of {} bytes", img.data.len()),
            expected: (img.width, img.height),
            got: (img.data.len() / img.channels.max(1), 1),
        });
    }
    if img.width == 0 || img.height == 0 || img.width > u32::MAX as usize || img.height > u32::MAX as usize {
        return Err(IoError::Write {
            path: path.to_path_buf(),
            detail: format!("cannot encode a {}x{} PNG", img.width, img.height),
        });
    }
    image::save_buffer_with_format(
        path,
        &img.data,
        img.width as u32,
        img.height as u32,
        color,
        image::ImageFormat::Png,
    )
    .map_err(|e| match e {
        image::ImageError::IoError(io) => IoError::from_write(path, io),
        other => IoError::Write { path: path.to_path_buf(), detail: other.to_string() },
    })
}

impl Image {
    /// A zero-filled image.
    pub fn new(width: usize, height: usize, channels: usize) -> Image {
        Image { width, height, channels, data: vec![0; width * height * channels] }
    }

    /// Sample `c` of pixel (x, y); no bounds check beyond the slice's own.
    #[inline]
    pub fn at(&self, x: usize, y: usize, c: usize) -> u8 {
        self.data[(y * self.width + x) * self.channels + c]
    }

    /// Integer luma `(77 R + 150 G + 29 B + 128) >> 8`; a gray image is copied.
    pub fn to_gray(&self) -> Image {
        if self.channels != 3 {
            return self.clone();
        }
        let data = self
            .data
            .chunks_exact(3)
            .map(|p| ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32 + 128) >> 8) as u8)
            .collect();
        Image { width: self.width, height: self.height, channels: 1, data }
    }

    /// Gray replicated into R, G and B; an RGB image is copied.
    pub fn to_rgb(&self) -> Image {
        if self.channels != 1 {
            return self.clone();
        }
        let data = self.data.iter().flat_map(|&v| [v, v, v]).collect();
        Image { width: self.width, height: self.height, channels: 3, data }
    }

    /// A `w`×`h` image whose pixel (x, y) is this image's pixel
    /// (min(x, W-1), min(y, H-1)): the right column and bottom row are
    /// replicated outwards. A smaller `w`/`h` crops from the top-left. An empty
    /// source gives a zero image.
    pub fn pad_replicate(&self, w: usize, h: usize) -> Image {
        let c = self.channels;
        let mut out = Image::new(w, h, c);
        if self.width == 0 || self.height == 0 {
            return out;
        }
        for y in 0..h {
            let sy = y.min(self.height - 1);
            let src_row = &self.data[sy * self.width * c..(sy + 1) * self.width * c];
            let dst_row = &mut out.data[y * w * c..(y + 1) * w * c];
            let copy = w.min(self.width);
            dst_row[..copy * c].copy_from_slice(&src_row[..copy * c]);
            let last = &src_row[(self.width - 1) * c..self.width * c];
            for x in copy..w {
                dst_row[x * c..(x + 1) * c].copy_from_slice(last);
            }
        }
        out
    }

    /// Area-average resampling to `w`×`h`: each output pixel is the mean of the
    /// source area it covers, with fractional weights at the edges, so any
    /// ratio works (integer-ratio downscaling is a plain box average; upscaling
    /// degrades to nearest-neighbour with blended seams). Rounded to nearest.
    pub fn resize_area(&self, w: usize, h: usize) -> Image {
        let c = self.channels;
        let mut out = Image::new(w, h, c);
        if self.width == 0 || self.height == 0 || w == 0 || h == 0 {
            return out;
        }
        let wx = area_weights(self.width, w);
        let wy = area_weights(self.height, h);
        // Horizontal pass into f32, then vertical.
        let mut tmp = vec![0f32; self.height * w * c];
        for y in 0..self.height {
            let row = &self.data[y * self.width * c..(y + 1) * self.width * c];
            for (ox, taps) in wx.iter().enumerate() {
                for ch in 0..c {
                    let mut s = 0f32;
                    for &(sx, wt) in taps {
                        s += row[sx * c + ch] as f32 * wt;
                    }
                    tmp[(y * w + ox) * c + ch] = s;
                }
            }
        }
        for (oy, taps) in wy.iter().enumerate() {
            for i in 0..w * c {
                let mut s = 0f32;
                for &(sy, wt) in taps {
                    s += tmp[sy * w * c + i] * wt;
                }
                out.data[oy * w * c + i] = (s + 0.5).floor().clamp(0.0, 255.0) as u8;
            }
        }
        out
    }
}

/// For each of `dst` output cells, the source indices and normalised weights
/// of the source interval [i*src/dst, (i+1)*src/dst).
pub(crate) fn area_weights(src: usize, dst: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|i| {
            let a = i as f64 * scale;
            let b = (i + 1) as f64 * scale;
            let mut taps = Vec::new();
            let mut j = a.floor() as usize;
            while (j as f64) < b && j < src {
                let ov = (b.min(j as f64 + 1.0) - a.max(j as f64)).max(0.0);
                if ov > 1e-12 {
                    taps.push((j, (ov / (b - a)) as f32));
                }
                j += 1;
            }
            taps
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unique scratch directory under the system temp dir.
    pub(crate) fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!(
            "urs-hostsim-{}-{}-{}",
            name,
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0)
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    // --- A tiny PNG writer (stored deflate) for colour types the image crate
    // cannot encode, i.e. palette files. Test-only.
    fn crc32(data: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for &b in data {
            crc ^= b as u32;
            for _ in 0..8 {
                crc = if crc & 1 != 0 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
            }
        }
        !crc
    }

    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], body: &[u8]) {
        out.extend_from_slice(&(body.len() as u32).to_be_bytes());
        let mut c = kind.to_vec();
        c.extend_from_slice(body);
        out.extend_from_slice(&c);
        out.extend_from_slice(&crc32(&c).to_be_bytes());
    }

    /// `rows` are already-packed scanlines (without filter byte).
    pub(crate) fn raw_png(
        w: u32,
        h: u32,
        bit_depth: u8,
        color_type: u8,
        rows: &[Vec<u8>],
        extra: &[(&[u8; 4], Vec<u8>)],
    ) -> Vec<u8> {
        let mut raw = Vec::new();
        for r in rows {
            raw.push(0u8);
            raw.extend_from_slice(r);
        }
        let mut z = vec![0x78, 0x01];
        for (i, blk) in raw.chunks(65535).enumerate() {
            let last = (i + 1) * 65535 >= raw.len();
            z.push(last as u8);
            z.extend_from_slice(&(blk.len() as u16).to_le_bytes());
            z.extend_from_slice(&(!(blk.len() as u16)).to_le_bytes());
            z.extend_from_slice(blk);
        }
        let (mut a, mut b) = (1u32, 0u32);
        for &x in &raw {
            a = (a + x as u32) % 65521;
            b = (b + a) % 65521;
        }
        z.extend_from_slice(&((b << 16) | a).to_be_bytes());
        let mut out = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(&w.to_be_bytes());
        ihdr.extend_from_slice(&h.to_be_bytes());
        ihdr.extend_from_slice(&[bit_depth, color_type, 0, 0, 0]);
        chunk(&mut out, b"IHDR", &ihdr);
        for (k, body) in extra {
            chunk(&mut out, k, body);
        }
        chunk(&mut out, b"IDAT", &z);
        chunk(&mut out, b"IEND", &[]);
        out
    }

    #[test]
    fn gray_and_rgb_roundtrip() {
        let d = scratch("img-rt");
        let g = Image { width: 3, height: 2, channels: 1, data: vec![0, 10, 20, 30, 40, 255] };
        write_png(&d.join("g.png"), &g).unwrap();
        assert_eq!(read_image(&d.join("g.png")).unwrap(), g);
        let c = Image { width: 2, height: 1, channels: 3, data: vec![1, 2, 3, 250, 251, 252] };
        write_png(&d.join("c.png"), &c).unwrap();
        assert_eq!(read_image(&d.join("c.png")).unwrap(), c);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn alpha_16bit_and_palette_are_flattened() {
        let d = scratch("img-types");
        // RGBA8: alpha dropped.
        image::save_buffer_with_format(
            d.join("rgba.png"),
            &[10, 20, 30, 0, 40, 50, 60, 255],
            2,
            1,
            image::ExtendedColorType::Rgba8,
            image::ImageFormat::Png,
        )
        .unwrap();
        let im = read_image(&d.join("rgba.png")).unwrap();
        assert_eq!((im.channels, im.data.clone()), (3, vec![10, 20, 30, 40, 50, 60]));
        // Gray+alpha 8.
        image::save_buffer_with_format(
            d.join("la.png"),
            &[7, 0, 9, 128],
            2,
            1,
            image::ExtendedColorType::La8,
            image::ImageFormat::Png,
        )
        .unwrap();
        let im = read_image(&d.join("la.png")).unwrap();
        assert_eq!((im.channels, im.data.clone()), (1, vec![7, 9]));
        // 16-bit gray: high byte.
        let b16 = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(3, 1, vec![0x1234, 0xffff, 0x00ff]).unwrap();
        b16.save_with_format(d.join("g16.png"), image::ImageFormat::Png).unwrap();
        assert_eq!(read_image(&d.join("g16.png")).unwrap().data, vec![0x12, 0xff, 0x00]);
        // 16-bit RGBA: high bytes, alpha dropped.
        let b16 = image::ImageBuffer::<image::Rgba<u16>, Vec<u16>>::from_raw(1, 1, vec![0x0a00, 0x0bff, 0xff00, 5]).unwrap();
        b16.save_with_format(d.join("rgba16.png"), image::ImageFormat::Png).unwrap();
        let im = read_image(&d.join("rgba16.png")).unwrap();
        assert_eq!((im.channels, im.data), (3, vec![0x0a, 0x0b, 0xff]));
        // 8-bit palette with tRNS: expanded to RGB, alpha dropped.
        let plte = vec![0, 0, 0, 200, 100, 50, 1, 2, 3];
        let png = raw_png(3, 1, 8, 3, &[vec![1, 2, 0]], &[(b"PLTE", plte.clone()), (b"tRNS", vec![255, 0, 128])]);
        std::fs::write(d.join("pal.png"), png).unwrap();
        let im = read_image(&d.join("pal.png")).unwrap();
        assert_eq!((im.channels, im.data), (3, vec![200, 100, 50, 1, 2, 3, 0, 0, 0]));
        // 2-bit palette: four pixels packed in one byte (indices 2,1,0,2).
        let png = raw_png(4, 1, 2, 3, &[vec![0b10_01_00_10]], &[(b"PLTE", plte)]);
        std::fs::write(d.join("pal2.png"), png).unwrap();
        let im = read_image(&d.join("pal2.png")).unwrap();
        assert_eq!(im.data, vec![1, 2, 3, 200, 100, 50, 0, 0, 0, 1, 2, 3]);
        // 4-bit gray expands to 8-bit (0xF -> 255).
        let png = raw_png(2, 1, 4, 0, &[vec![0xf0]], &[]);
        std::fs::write(d.join("g4.png"), png).unwrap();
        assert_eq!(read_image(&d.join("g4.png")).unwrap().data, vec![255, 0]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let d = scratch("img-bad");
        assert!(matches!(read_image(&d.join("nope.png")), Err(IoError::Missing { .. })));
        std::fs::write(d.join("txt.png"), b"hello, not a png").unwrap();
        assert!(matches!(read_image(&d.join("txt.png")), Err(IoError::NotImage { .. })));
        let good = raw_png(2, 2, 8, 0, &[vec![1, 2], vec![3, 4]], &[]);
        std::fs::write(d.join("cut.png"), &good[..good.len() - 20]).unwrap();
        assert!(read_image(&d.join("cut.png")).is_err());
        let bad = Image { width: 2, height: 2, channels: 3, data: vec![0; 5] };
        assert!(matches!(write_png(&d.join("x.png"), &bad), Err(IoError::SizeMismatch { .. })));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn gray_formula_and_rgb() {
        let im = Image { width: 4, height: 1, channels: 3, data: vec![255, 255, 255, 255, 0, 0, 0, 255, 0, 10, 20, 30] };
        let g = im.to_gray();
        // (77*255+128)>>8 = 77, (150*255+128)>>8 = 149, (770+3000+870+128)>>8 = 18
        assert_eq!(g.data, vec![255, 77, 149, 18]);
        assert_eq!(g.channels, 1);
        let rgb = g.to_rgb();
        assert_eq!(rgb.data[3..6], [77, 77, 77]);
        assert_eq!(rgb.to_gray().data, g.data);
    }

    #[test]
    fn pad_replicates_right_and_bottom() {
        let im = Image { width: 2, height: 2, channels: 1, data: vec![1, 2, 3, 4] };
        let p = im.pad_replicate(4, 3);
        assert_eq!(p.data, vec![1, 2, 2, 2, 3, 4, 4, 4, 3, 4, 4, 4]);
        let c = Image { width: 1, height: 1, channels: 3, data: vec![9, 8, 7] }.pad_replicate(2, 1);
        assert_eq!(c.data, vec![9, 8, 7, 9, 8, 7]);
        assert_eq!(im.pad_replicate(1, 1).data, vec![1]);
    }

    #[test]
    fn area_resize_known_values() {
        // 4x2 -> 2x1: plain 2x2 box means (rounded half up).
        let im = Image { width: 4, height: 2, channels: 1, data: vec![0, 2, 10, 20, 4, 6, 30, 41] };
        assert_eq!(im.resize_area(2, 1).data, vec![3, 25]);
        // 3 -> 2: out0 = (0 + 0.5*30)/1.5 = 10, out1 = (0.5*30 + 60)/1.5 = 50.
        let im = Image { width: 3, height: 1, channels: 1, data: vec![0, 30, 60] };
        assert_eq!(im.resize_area(2, 1).data, vec![10, 50]);
        // Identity and constant RGB.
        let im = Image { width: 5, height: 3, channels: 3, data: (0..45).map(|i| i as u8).collect() };
        assert_eq!(im.resize_area(5, 3), im);
        let k = Image { width: 7, height: 5, channels: 3, data: vec![77; 105] };
        assert!(k.resize_area(3, 2).data.iter().all(|&v| v == 77));
        assert!(k.resize_area(11, 9).data.iter().all(|&v| v == 77));
    }
}
