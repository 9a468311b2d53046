//! A whole BTF in memory (linear RGB `f32`), for single-process runs,
//! evaluation and benchmarks. Cluster jobs never hold one: they work tile
//! by tile.

use anyhow::{bail, Context, Result};
use btfio::synth::SyntheticBtf;
use btfio::{BtfArchive, Rect, RgbImage, TileSamples};
use planner::Layout;
use rayon::prelude::*;

/// Values of pair p = light·n + view, pixel i (row-major), channel c at
/// `data[(p * pixels + i) * 3 + c]`.
pub struct FullBtf {
    pub layout: Layout,
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// Refuse in-memory BTFs above this many bytes unless asked.
pub const DEFAULT_MEMORY_LIMIT: u64 = 12 << 30;

impl FullBtf {
    pub fn zeros(layout: Layout, width: usize, height: usize, limit: u64) -> Result<Self> {
        let n = layout.len() as u64;
        let bytes = (n * n)
            .checked_mul(width as u64)
            .and_then(|b| b.checked_mul(height as u64))
            .and_then(|b| b.checked_mul(12))
            .unwrap_or(u64::MAX);
        if bytes > limit {
            bail!(
                "a {width}×{height} px BTF with {n}×{n} pairs needs {:.1} GiB in memory, over the {:.1} GiB limit; \
                 raise --max-memory-gib or reconstruct tile by tile on a cluster",
                bytes as f64 / (1u64 << 30) as f64,
                limit as f64 / (1u64 << 30) as f64
            );
        }
        Ok(Self {
            layout,
            width,
            height,
            data: vec![0.0; (bytes / 4) as usize],
        })
    }

    pub fn n_pairs(&self) -> usize {
        self.layout.len() * self.layout.len()
    }

    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// Reads every image of an archive (all pairs must be present).
    pub fn load(archive: &BtfArchive, limit: u64) -> Result<Self> {
        let (w, h) = archive.image_size();
        let mut full = Self::zeros(archive.layout().clone(), w, h, limit)?;
        let n = full.layout.len();
        let px = w * h;
        full.data
            .par_chunks_mut(px * 3)
            .enumerate()
            .try_for_each(|(p, dst)| -> Result<()> {
                let img = archive.read_image(p / n, p % n)?;
                dst.copy_from_slice(&img.data);
                Ok(())
            })
            .with_context(|| format!("reading {}", archive.path().display()))?;
        Ok(full)
    }

    /// Evaluates the synthetic material.
    pub fn from_synth(s: &SyntheticBtf) -> Result<Self> {
        let size = s.size();
        let mut full = Self::zeros(s.layout.clone(), size, size, DEFAULT_MEMORY_LIMIT)?;
        let n = full.layout.len();
        full.data
            .par_chunks_mut(size * size * 3)
            .enumerate()
            .for_each(|(p, dst)| {
                dst.copy_from_slice(&s.image(p / n, p % n).data);
            });
        Ok(full)
    }

    pub fn pair_slice(&self, light: usize, view: usize) -> &[f32] {
        let p = light * self.layout.len() + view;
        let len = self.pixels() * 3;
        &self.data[p * len..(p + 1) * len]
    }

    pub fn image(&self, light: usize, view: usize) -> RgbImage {
        RgbImage {
            width: self.width,
            height: self.height,
            data: self.pair_slice(light, view).to_vec(),
        }
    }

    /// The samples of `pairs` over `rect`, pixel-major.
    pub fn tile_samples(&self, pairs: &[(usize, usize)], rect: Rect) -> TileSamples {
        let crops: Vec<Vec<f32>> = pairs
            .iter()
            .map(|&(l, v)| {
                rect.crop(&RgbImage {
                    width: self.width,
                    height: self.height,
                    data: self.pair_slice(l, v).to_vec(),
                })
            })
            .collect();
        TileSamples::from_pair_crops(rect, &crops)
    }

    /// Writes a reconstructed tile (pixels × all pairs × 3, pixel-major in
    /// HU row-major pair order) into place.
    pub fn scatter_tile(&mut self, rect: Rect, values: &[f32]) {
        let np = self.n_pairs();
        let (w, px) = (self.width, self.pixels());
        for (i, pix) in values.chunks(np * 3).enumerate() {
            let (x, y) = (rect.x + i % rect.width, rect.y + i / rect.width);
            let dst_px = y * w + x;
            for p in 0..np {
                let d = (p * px + dst_px) * 3;
                self.data[d..d + 3].copy_from_slice(&pix[p * 3..p * 3 + 3]);
            }
        }
    }

    /// Copies a tile stored pair-major (`[pair][y][x][rgb]`, the cluster's
    /// tile EXR order) into place.
    pub fn scatter_pair_major_tile(&mut self, rect: Rect, values: &[f32]) {
        let (w, px) = (self.width, self.pixels());
        let tile_px = rect.pixels();
        for (p, img) in values.chunks(tile_px * 3).enumerate() {
            for row in 0..rect.height {
                let src = row * rect.width * 3;
                let dst = (p * px + (rect.y + row) * w + rect.x) * 3;
                self.data[dst..dst + rect.width * 3].copy_from_slice(&img[src..src + rect.width * 3]);
            }
        }
    }

    /// Mean over pixels of the Rec. 709 luminance, per pair (HU order).
    pub fn mean_luminance(&self) -> Vec<f64> {
        self.mean_abrdf()
            .chunks_exact(3)
            .map(|m| 0.2126 * m[0] + 0.7152 * m[1] + 0.0722 * m[2])
            .collect()
    }

    /// The mean ABRDF (average over pixels), per channel: `n × n × 3`.
    pub fn mean_abrdf(&self) -> Vec<f64> {
        let px = self.pixels();
        self.data
            .par_chunks(px * 3)
            .flat_map_iter(|img| {
                let mut s = [0.0f64; 3];
                for (i, v) in img.iter().enumerate() {
                    s[i % 3] += *v as f64;
                }
                s.map(|x| x / px as f64)
            })
            .collect()
    }
}

/// Error of a reconstruction against a reference, over every pair, pixel
/// and channel, in linear units.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct BtfError {
    pub rmse: f64,
    /// RMSE over the unmeasured pairs only.
    pub rmse_unmeasured: f64,
    /// RMSE / mean of the reference.
    pub relative_rmse: f64,
    /// 20 log10(peak / RMSE) with peak = the reference's 99.9th percentile.
    pub psnr_db: f64,
    pub max_abs: f64,
}

pub fn compare(reference: &FullBtf, test: &FullBtf, measured: &[(usize, usize)]) -> Result<BtfError> {
    if reference.layout.directions != test.layout.directions {
        bail!(
            "the two BTFs have different layouts ({:?}, {} directions vs {:?}, {} directions)",
            reference.layout.name,
            reference.layout.len(),
            test.layout.name,
            test.layout.len()
        );
    }
    if (reference.width, reference.height) != (test.width, test.height) {
        bail!(
            "the two BTFs differ in image size: {}×{} vs {}×{} px",
            reference.width,
            reference.height,
            test.width,
            test.height
        );
    }
    let n = reference.layout.len();
    let mut is_measured = vec![false; n * n];
    for &(l, v) in measured {
        is_measured[l * n + v] = true;
    }
    let len = reference.pixels() * 3;
    let per_pair: Vec<(f64, f64, f64)> = reference
        .data
        .par_chunks(len)
        .zip(test.data.par_chunks(len))
        .map(|(a, b)| {
            let mut se = 0.0;
            let mut sum = 0.0;
            let mut mx = 0.0f64;
            for (x, y) in a.iter().zip(b) {
                let d = (*x - *y) as f64;
                se += d * d;
                sum += *x as f64;
                mx = mx.max(d.abs());
            }
            (se, sum, mx)
        })
        .collect();
    let total = (n * n * len) as f64;
    let se: f64 = per_pair.iter().map(|t| t.0).sum();
    let unmeasured: Vec<f64> = per_pair
        .iter()
        .zip(&is_measured)
        .filter(|(_, m)| !**m)
        .map(|(t, _)| t.0)
        .collect();
    let mean = per_pair.iter().map(|t| t.1).sum::<f64>() / total;
    let rmse = (se / total).sqrt();
    let mut sample: Vec<f32> = reference.data.iter().step_by(7).copied().collect();
    let k = ((sample.len() as f64) * 0.999) as usize;
    let peak = if sample.is_empty() {
        0.0
    } else {
        let k = k.min(sample.len() - 1);
        *sample.select_nth_unstable_by(k, f32::total_cmp).1 as f64
    };
    Ok(BtfError {
        rmse,
        rmse_unmeasured: if unmeasured.is_empty() {
            0.0
        } else {
            (unmeasured.iter().sum::<f64>() / (unmeasured.len() * len) as f64).sqrt()
        },
        relative_rmse: if mean > 0.0 { rmse / mean } else { f64::NAN },
        psnr_db: if rmse > 0.0 {
            20.0 * (peak / rmse).log10()
        } else {
            f64::INFINITY
        },
        max_abs: per_pair.iter().map(|t| t.2).fold(0.0, f64::max),
    })
}
