//! Image metrics for comparing renderings (SPEC §9): MSE and PSNR on the
//! 8-bit scale, mean ΔE76 and CIEDE2000 in L*a*b* (sRGB, D65), and SSIM.

pub mod color;
pub mod ssim;

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::Serialize;

/// An 8-bit sRGB image, row-major RGB.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb8Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width × height × 3` bytes, row-major RGB.
    pub data: Vec<u8>,
}

impl Rgb8Image {
    /// Reads an 8-bit RGB or RGBA PNG (alpha dropped) or greyscale PNG.
    pub fn read_png(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = decoder
            .read_info()
            .with_context(|| format!("{}: not a PNG", path.display()))?;
        let (w, h) = (reader.info().width as usize, reader.info().height as usize);
        if w.saturating_mul(h) > btfio::codec::MAX_PIXELS {
            bail!("{}: {w}×{h} px is over the size limit", path.display());
        }
        let mut buf = vec![0; reader.output_buffer_size().context("PNG size")?];
        let frame = reader
            .next_frame(&mut buf)
            .with_context(|| format!("{}: PNG data", path.display()))?;
        let bytes = &buf[..frame.buffer_size()];
        let data: Vec<u8> = match frame.color_type {
            png::ColorType::Rgb => bytes.to_vec(),
            png::ColorType::Rgba => bytes.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
            png::ColorType::Grayscale => bytes.iter().flat_map(|&g| [g, g, g]).collect(),
            png::ColorType::GrayscaleAlpha => bytes.chunks_exact(2).flat_map(|p| [p[0], p[0], p[0]]).collect(),
            other => bail!("{}: unsupported PNG colour type {other:?}", path.display()),
        };
        Ok(Self {
            width: w,
            height: h,
            data,
        })
    }

    /// Writes the image as an 8-bit RGB PNG.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(&self.data)?;
        Ok(())
    }
}

/// The metrics of one image pair (means over pixels).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ImageMetrics {
    /// Mean squared error over pixels and channels, 8-bit scale.
    pub mse: f64,
    /// 10 log10(255² / MSE); `None` (JSON null) for identical images.
    pub psnr: Option<f64>,
    /// Mean ΔE76 in L*a*b* (sRGB, D65).
    pub delta_e76: f64,
    /// Mean CIEDE2000 ΔE in L*a*b* (sRGB, D65).
    pub delta_e2000: f64,
    /// SSIM, the mean of the three channels'.
    pub ssim: f64,
}

/// The metrics of two images of the same size; differing sizes and empty
/// images are errors.
pub fn compare_images(a: &Rgb8Image, b: &Rgb8Image) -> Result<ImageMetrics> {
    if (a.width, a.height) != (b.width, b.height) {
        bail!(
            "images differ in size: {}×{} vs {}×{}",
            a.width,
            a.height,
            b.width,
            b.height
        );
    }
    if a.width == 0 || a.height == 0 {
        bail!("empty images");
    }
    let n = a.width * a.height;
    let mse = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(&x, &y)| (x as f64 - y as f64).powi(2))
        .sum::<f64>()
        / (3 * n) as f64;
    let (mut e76, mut e00) = (0.0, 0.0);
    for (p, q) in a.data.chunks_exact(3).zip(b.data.chunks_exact(3)) {
        let (la, lb) = (
            color::srgb8_to_lab([p[0], p[1], p[2]]),
            color::srgb8_to_lab([q[0], q[1], q[2]]),
        );
        e76 += color::delta_e76(la, lb);
        e00 += color::delta_e2000(la, lb);
    }
    let channel = |img: &Rgb8Image, c: usize| {
        img.data
            .iter()
            .skip(c)
            .step_by(3)
            .map(|&v| v as f64)
            .collect::<Vec<f64>>()
    };
    let ssim = (0..3)
        .map(|c| ssim::ssim_channel(&channel(a, c), &channel(b, c), a.width, a.height))
        .sum::<f64>()
        / 3.0;
    Ok(ImageMetrics {
        mse,
        psnr: if mse > 0.0 {
            Some(10.0 * (255.0 * 255.0 / mse).log10())
        } else {
            None
        },
        delta_e76: e76 / n as f64,
        delta_e2000: e00 / n as f64,
        ssim,
    })
}
