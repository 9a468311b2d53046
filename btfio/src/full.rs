//! A whole BTF in memory (linear RGB `f32`), for single-process runs,
//! evaluation and benchmarks. Cluster jobs never hold one: they work tile
//! by tile.

use planner::Layout;
use rayon::prelude::*;

use crate::error::{BtfError, Result};
use crate::synth::SyntheticBtf;
use crate::{BtfArchive, Rect, RgbImage, TileSamples};

/// Values of pair p = light·n + view, pixel i (row-major), channel c at
/// `data[(p * pixels + i) * 3 + c]`.
pub struct FullBtf {
    /// The direction layout; n is its number of directions.
    pub layout: Layout,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// All values, in the order above (n² × pixels × 3).
    pub data: Vec<f32>,
}

/// Refuse in-memory BTFs above this many bytes unless asked.
pub const DEFAULT_MEMORY_LIMIT: u64 = 12 << 30;

impl FullBtf {
    /// An all-zero BTF, or [`BtfError::OverMemoryLimit`] if it would take more
    /// than `limit` bytes (12 bytes per pixel and pair).
    pub fn zeros(layout: Layout, width: usize, height: usize, limit: u64) -> Result<Self> {
        let n = layout.len() as u64;
        let bytes = Self::bytes_for(&layout, width, height);
        if bytes > limit {
            return Err(BtfError::OverMemoryLimit {
                width,
                height,
                directions: n as usize,
                need_gib: bytes as f64 / (1u64 << 30) as f64,
                limit_gib: limit as f64 / (1u64 << 30) as f64,
            });
        }
        Ok(Self {
            layout,
            width,
            height,
            data: vec![0.0; (bytes / 4) as usize],
        })
    }

    /// Bytes a BTF of this layout and image size takes in memory (12 per
    /// pixel and pair; `u64::MAX` if that overflows).
    pub fn bytes_for(layout: &Layout, width: usize, height: usize) -> u64 {
        let n = layout.len() as u64;
        (n * n)
            .checked_mul(width as u64)
            .and_then(|b| b.checked_mul(height as u64))
            .and_then(|b| b.checked_mul(12))
            .unwrap_or(u64::MAX)
    }

    /// Number of (light, view) pairs: n².
    pub fn n_pairs(&self) -> usize {
        self.layout.len() * self.layout.len()
    }

    /// Number of pixels per image.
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
                // The reader's errors name the archive and the pair.
                let img = archive.read_image(p / n, p % n)?;
                dst.copy_from_slice(&img.data);
                Ok(())
            })?;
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

    /// The image of pair (light, view), row-major RGB, borrowed from `data`.
    pub fn pair_slice(&self, light: usize, view: usize) -> &[f32] {
        let p = light * self.layout.len() + view;
        let len = self.pixels() * 3;
        &self.data[p * len..(p + 1) * len]
    }

    /// A copy of the image of pair (light, view).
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
        // A transposition: bands of pairs in parallel, each reading a short
        // contiguous run per pixel and writing its pairs' images in order
        // (one pixel at a time across all pairs strided every write).
        const BAND: usize = 16;
        let np = self.n_pairs();
        let (w, px) = (self.width, self.pixels());
        assert_eq!(values.len(), rect.pixels() * np * 3, "tile {rect}: output size");
        if px == 0 || np == 0 {
            return;
        }
        self.data
            .par_chunks_mut(px * 3 * BAND)
            .enumerate()
            .for_each(|(b, dst)| {
                let (p0, k) = (b * BAND, dst.len() / (px * 3));
                for (i, pix) in values.chunks_exact(np * 3).enumerate() {
                    let dst_px = (rect.y + i / rect.width) * w + rect.x + i % rect.width;
                    let src = &pix[p0 * 3..(p0 + k) * 3];
                    for (j, v) in src.chunks_exact(3).enumerate() {
                        let d = (j * px + dst_px) * 3;
                        dst[d..d + 3].copy_from_slice(v);
                    }
                }
            });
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

    /// Mean over pixels of the Rec. 709 luminance, per pair (HU order):
    /// [`crate::slices::mean_luminance_hu`], the values slices are cut from.
    pub fn mean_luminance(&self) -> Vec<f64> {
        crate::slices::mean_luminance_hu(self).expect("a BTF in memory holds every pair")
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scatter_tile_puts_every_value_where_the_naive_loop_does() {
        let layout = Layout::ubo2003();
        let (w, h) = (7, 5);
        let mut full = FullBtf::zeros(layout.clone(), w, h, u64::MAX).unwrap();
        let np = full.n_pairs();
        let tiles = [
            Rect {
                x: 0,
                y: 0,
                width: 4,
                height: 5,
            },
            Rect {
                x: 4,
                y: 0,
                width: 3,
                height: 2,
            },
            Rect {
                x: 4,
                y: 2,
                width: 3,
                height: 3,
            },
        ];
        let value = |x: usize, y: usize, p: usize, c: usize| (((y * w + x) * np + p) * 3 + c) as f32;
        for t in tiles {
            let values: Vec<f32> = (0..t.pixels())
                .flat_map(|i| {
                    let (x, y) = (t.x + i % t.width, t.y + i / t.width);
                    (0..np * 3).map(move |k| value(x, y, k / 3, k % 3))
                })
                .collect();
            full.scatter_tile(t, &values);
        }
        for p in 0..np {
            let img = full.pair_slice(p / layout.len(), p % layout.len());
            for (k, v) in img.iter().enumerate() {
                let (px, c) = (k / 3, k % 3);
                assert_eq!(*v, value(px % w, px / w, p, c), "pair {p} pixel {px} channel {c}");
            }
        }
    }
}
