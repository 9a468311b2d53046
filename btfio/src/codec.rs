//! Image codecs: 8-bit sRGB JPEG and half-float EXR, to and from linear RGB
//! `f32` (row-major, row 0 = top, channels interleaved).

use std::io::Cursor;

use exr::prelude::*;

/// A decoded linear RGB image.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width × height × 3`, row-major.
    pub data: Vec<f32>,
}

/// Images larger than this (pixels) are refused before anything is
/// allocated: a corrupt header must not take the machine down.
pub const MAX_PIXELS: usize = 1 << 28;

/// Most pixels a compressed image may claim per byte of its file. Deflate
/// and JPEG cannot compress much beyond ~1000:1 (a uniform image); a header
/// claiming more is corrupt or hostile, and its decode buffer is not
/// allocated.
pub const MAX_PIXELS_PER_BYTE: usize = 4096;

/// Refuses a claimed image size the file cannot hold (see [`MAX_PIXELS`],
/// [`MAX_PIXELS_PER_BYTE`]).
pub fn check_claim(kind: &str, w: usize, h: usize, bytes: usize) -> std::result::Result<(), String> {
    let px = w.saturating_mul(h);
    if px > MAX_PIXELS {
        return Err(format!(
            "{kind} claims {w}×{h} px, more than the {MAX_PIXELS}-pixel limit"
        ));
    }
    if px > bytes.saturating_mul(MAX_PIXELS_PER_BYTE) {
        return Err(format!(
            "{kind} claims {w}×{h} px in {bytes} bytes: more than any real image compresses to"
        ));
    }
    Ok(())
}

/// The largest finite half-float value.
pub const HALF_MAX: f32 = 65504.0;

fn srgb_to_linear_lut() -> &'static [f32; 256] {
    static LUT: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| {
        let mut t = [0.0; 256];
        for (i, v) in t.iter_mut().enumerate() {
            *v = srgb_to_linear(i as f32 / 255.0);
        }
        t
    })
}

/// The sRGB electro-optical transfer function (IEC 61966-2-1), in f32:
/// [`planner::color::srgb_decode_f32`].
pub use planner::color::srgb_decode_f32 as srgb_to_linear;
/// Inverse of [`srgb_to_linear`]: [`planner::color::srgb_encode_f32`].
pub use planner::color::srgb_encode_f32 as linear_to_srgb;

/// Width and height from a JPEG header, without decoding the image.
pub fn jpeg_size(bytes: &[u8]) -> std::result::Result<(usize, usize), String> {
    let mut dec = jpeg_decoder::Decoder::new(Cursor::new(bytes));
    dec.read_info().map_err(|e| format!("JPEG header: {e}"))?;
    let info = dec.info().ok_or("JPEG without frame header")?;
    Ok((info.width as usize, info.height as usize))
}

/// Decodes an 8-bit sRGB JPEG (RGB or greyscale) to linear RGB.
pub fn decode_jpeg(bytes: &[u8]) -> std::result::Result<RgbImage, String> {
    let (w, h) = jpeg_size(bytes)?;
    check_claim("JPEG", w, h, bytes.len())?;
    let mut dec = jpeg_decoder::Decoder::new(Cursor::new(bytes));
    let pixels = dec.decode().map_err(|e| format!("JPEG data: {e}"))?;
    let info = dec.info().ok_or("JPEG without frame header")?;
    let lut = srgb_to_linear_lut();
    let data: Vec<f32> = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels.iter().map(|&b| lut[b as usize]).collect(),
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&b| [lut[b as usize]; 3]).collect(),
        other => {
            return Err(format!(
                "unsupported JPEG pixel format {other:?} (need 8-bit RGB or greyscale)"
            ))
        }
    };
    if data.len() != w * h * 3 {
        return Err(format!("JPEG decoded to {} values, expected {}", data.len(), w * h * 3));
    }
    Ok(RgbImage {
        width: w,
        height: h,
        data,
    })
}

/// Encodes linear RGB as an 8-bit sRGB JPEG after scaling by `exposure`
/// and clipping to [0, 1].
pub fn encode_jpeg(img: &RgbImage, exposure: f32, quality: u8) -> std::result::Result<Vec<u8>, String> {
    let bytes: Vec<u8> = img
        .data
        .iter()
        .map(|&v| (255.0 * linear_to_srgb((v * exposure).clamp(0.0, 1.0))).round() as u8)
        .collect();
    let mut out = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut out, quality);
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_4_4);
    let (w, h) = (
        u16::try_from(img.width).map_err(|_| "JPEG width over 65535")?,
        u16::try_from(img.height).map_err(|_| "JPEG height over 65535")?,
    );
    enc.encode(&bytes, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| format!("JPEG encoding: {e}"))?;
    Ok(out)
}

/// Width and height of an EXR's first layer, from its header.
pub fn exr_size(bytes: &[u8]) -> std::result::Result<(usize, usize), String> {
    let meta =
        exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false).map_err(|e| format!("EXR header: {e}"))?;
    // The layer decode_exr reads: the first with R, G and B channels.
    let has = |h: &exr::meta::header::Header, c: &str| h.channels.list.iter().any(|ch| ch.name.eq(c));
    let header = meta
        .headers
        .iter()
        .find(|h| has(h, "R") && has(h, "G") && has(h, "B"))
        .ok_or("EXR without an RGB layer")?;
    Ok((header.layer_size.width(), header.layer_size.height()))
}

/// Decodes the first RGB layer of an EXR (any sample type) to `f32`.
pub fn decode_exr(bytes: &[u8]) -> std::result::Result<RgbImage, String> {
    // The files this project writes, directly (the same values; the exr crate for any other file).
    if let Some(image) = crate::exr_read::decode_own(bytes) {
        return Ok(image);
    }
    decode_exr_by_the_crate(bytes)
}

/// [`decode_exr`] through the exr crate only (any EXR it reads).
pub fn decode_exr_by_the_crate(bytes: &[u8]) -> std::result::Result<RgbImage, String> {
    let (w, h) = exr_size(bytes)?;
    check_claim("EXR", w, h, bytes.len())?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |size, _| (size.width(), vec![0f32; size.width() * size.height() * 3]),
            |(width, buf): &mut (usize, Vec<f32>), pos, (r, g, b): (f32, f32, f32)| {
                let i = (pos.y() * *width + pos.x()) * 3;
                buf[i] = r;
                buf[i + 1] = g;
                buf[i + 2] = b;
            },
        )
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| format!("EXR data: {e}"))?;
    let layer = image.layer_data;
    Ok(RgbImage {
        width: layer.size.width(),
        height: layer.size.height(),
        data: layer.channel_data.pixels.1,
    })
}

/// Encodes linear RGB as a half-float, ZIP-compressed scanline EXR.
/// Values beyond the half-float range are clamped to ±65504 (NaN to 0);
/// returns the bytes and how many values were clamped.
pub fn encode_exr_half(img: &RgbImage) -> std::result::Result<(Vec<u8>, usize), String> {
    encode_exr_half_with(img, ExrCompression::Zip)
}

/// The compression of the EXRs a writer makes (all lossless on the half
/// values): one setting for the archive writer (`btfio::write_btf_with`)
/// and the cluster's tile EXRs. The default is RLE (fast); `Zip` (16
/// scanlines per block) is smaller and slower to encode, `None` fastest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExrCompression {
    /// Run-length encoding (the default).
    #[default]
    Rle,
    /// ZIP compression, 16 scanlines per block.
    Zip,
    /// No compression.
    None,
}

impl ExrCompression {
    /// The variants' names, as `Display` writes and `FromStr` reads them.
    pub const NAMES: &'static [&'static str] = &["rle", "zip", "none"];

    /// The exr crate's setting.
    pub fn exr(self) -> Compression {
        match self {
            Self::Rle => Compression::RLE,
            Self::Zip => Compression::ZIP16,
            Self::None => Compression::Uncompressed,
        }
    }
}

impl std::fmt::Display for ExrCompression {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Rle => "rle",
            Self::Zip => "zip",
            Self::None => "none",
        })
    }
}

impl std::str::FromStr for ExrCompression {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "rle" => Ok(Self::Rle),
            "zip" => Ok(Self::Zip),
            "none" => Ok(Self::None),
            o => Err(format!("EXR compression {o:?} is not one of rle, zip, none")),
        }
    }
}

/// A value as the half-float EXR writer stores it: NaN as 0, beyond the
/// half range clamped to it, else rounded to the nearest half.
pub fn as_written_half(v: f32) -> f32 {
    if v.is_nan() {
        0.0
    } else {
        f16::from_f32(v.clamp(-HALF_MAX, HALF_MAX)).to_f32()
    }
}

/// Rounds values in place as [`encode_exr_half`] stores them
/// ([`as_written_half`]): a figure computed in memory then compares
/// with one computed from written images.
pub fn round_to_half(values: &mut [f32]) {
    values.iter_mut().for_each(|v| *v = as_written_half(*v));
}

/// [`encode_exr_half`] with a chosen compression (scanline blocks), by
/// the direct writer ([`crate::exr_write`]: the exr crate's bytes, faster).
pub fn encode_exr_half_with(
    img: &RgbImage,
    compression: ExrCompression,
) -> std::result::Result<(Vec<u8>, usize), String> {
    crate::exr_write::encode_rgb_f32(img.width, img.height, &img.data, compression)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: usize, h: usize) -> RgbImage {
        let data = (0..w * h * 3).map(|i| (i % 97) as f32 / 96.0).collect();
        RgbImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn exr_round_trip_is_exact_for_half_values_and_clamps_beyond_half() {
        let mut img = gradient(7, 5);
        img.data[0] = 1e6;
        img.data[1] = -1e6;
        let (bytes, clamped) = encode_exr_half(&img).unwrap();
        assert_eq!(clamped, 2);
        assert_eq!(exr_size(&bytes).unwrap(), (7, 5));
        let back = decode_exr(&bytes).unwrap();
        assert_eq!(back.data[0], 65504.0);
        assert_eq!(back.data[1], -65504.0);
        for (a, b) in img.data.iter().zip(&back.data).skip(2) {
            assert!((a - b).abs() <= a.abs() * 1e-3);
        }
    }

    #[test]
    fn jpeg_round_trip_is_close() {
        let img = gradient(16, 8);
        let bytes = encode_jpeg(&img, 1.0, 100).unwrap();
        assert_eq!(jpeg_size(&bytes).unwrap(), (16, 8));
        let back = decode_jpeg(&bytes).unwrap();
        let worst = img
            .data
            .iter()
            .zip(&back.data)
            .map(|(a, b)| (linear_to_srgb(*a) - linear_to_srgb(*b)).abs())
            .fold(0.0, f32::max);
        assert!(worst < 0.06, "{worst}");
    }

    #[test]
    fn srgb_curve_is_inverse() {
        for i in 0..=255 {
            let c = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(decode_jpeg(b"not a jpeg").is_err());
        assert!(decode_exr(b"not an exr").is_err());
        assert!(decode_exr(&[0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0]).is_err());
    }
}
