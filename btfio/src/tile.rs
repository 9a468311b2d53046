//! Tiles: rectangles of pixels across all direction pairs, the unit of
//! parallel work (SPEC §8), and the pixel-major sample buffers the
//! interpolation operator consumes.

use serde::{Deserialize, Serialize};

use crate::codec::RgbImage;
use crate::error::{BtfError, Result};

/// A pixel rectangle of the BTF's images.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Rect {
    /// Left column, in pixels from the image's left edge.
    pub x: usize,
    /// Top row, in pixels from the image's top edge.
    pub y: usize,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
}

impl std::fmt::Display for Rect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "(x {}, y {}, {}×{} px)", self.x, self.y, self.width, self.height)
    }
}

impl Rect {
    /// The central `edge`×`edge` px of a `width`×`height` image (all of it
    /// when smaller): the pixels an error estimate reads (the images are
    /// seamless textures, so a central crop stands for the rest).
    pub fn centred(width: usize, height: usize, edge: usize) -> Self {
        let (w, h) = (width.min(edge), height.min(edge));
        Rect {
            x: (width - w) / 2,
            y: (height - h) / 2,
            width: w,
            height: h,
        }
    }

    /// The whole of a `width`×`height` image.
    pub fn full(width: usize, height: usize) -> Self {
        Self {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// Number of pixels in the rect.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// Errors ([`BtfError::TileOutOfBounds`]) unless the rect is non-empty and
    /// lies inside a `width`×`height` image.
    pub fn check_within(&self, width: usize, height: usize) -> Result<()> {
        let ok = self.width > 0
            && self.height > 0
            && self.x.checked_add(self.width).is_some_and(|r| r <= width)
            && self.y.checked_add(self.height).is_some_and(|b| b <= height);
        if ok {
            Ok(())
        } else {
            Err(BtfError::TileOutOfBounds {
                rect: self.to_string(),
                width,
                height,
            })
        }
    }

    /// The rect's pixels of an image, row-major RGB.
    pub fn crop(&self, img: &RgbImage) -> Vec<f32> {
        self.crop_data(&img.data, img.width)
    }

    /// The rect's pixels of row-major RGB values of an image `width` px wide.
    pub fn crop_data(&self, data: &[f32], width: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.pixels() * 3);
        for row in self.y..self.y + self.height {
            let start = (row * width + self.x) * 3;
            out.extend_from_slice(&data[start..start + self.width * 3]);
        }
        out
    }

    /// Splits a `width × height` image into tiles of at most `tile × tile`.
    pub fn grid(width: usize, height: usize, tile: usize) -> Vec<Rect> {
        let tile = tile.max(1);
        let mut out = Vec::new();
        for y in (0..height).step_by(tile) {
            for x in (0..width).step_by(tile) {
                out.push(Rect {
                    x,
                    y,
                    width: tile.min(width - x),
                    height: tile.min(height - y),
                });
            }
        }
        out
    }
}

/// The measured samples of a tile, pixel-major: value of pixel p, sample s,
/// channel c at `data[(p * n_samples + s) * 3 + c]` (pixels row-major in
/// the rect). This is the layout [`planner::InterpolationOperator::apply_tile`] takes.
#[derive(Debug, Clone, PartialEq)]
pub struct TileSamples {
    /// The tile's pixels.
    pub rect: Rect,
    /// Number of samples (pairs) per pixel.
    pub n_samples: usize,
    /// The values, `rect.pixels() × n_samples × 3`, in the order above.
    pub data: Vec<f32>,
}

impl TileSamples {
    /// Transposes per-pair crops (each rect-sized, row-major RGB) into the
    /// pixel-major layout.
    pub fn from_pair_crops(rect: Rect, crops: &[Vec<f32>]) -> Self {
        Self::from_crops(rect, crops.iter().map(Vec::as_slice))
    }

    /// [`Self::from_pair_crops`] of crops stored one after another
    /// (`[sample][y][x][rgb]`, as a spill file holds a tile).
    pub fn from_sample_major(rect: Rect, values: &[f32]) -> Self {
        Self::from_crops(rect, values.chunks(rect.pixels().max(1) * 3))
    }

    fn from_crops<'a>(rect: Rect, crops: impl ExactSizeIterator<Item = &'a [f32]>) -> Self {
        let n = crops.len();
        let mut data = vec![0.0; rect.pixels() * n * 3];
        for (s, crop) in crops.enumerate() {
            for p in 0..rect.pixels() {
                let dst = (p * n + s) * 3;
                data[dst..dst + 3].copy_from_slice(&crop[p * 3..p * 3 + 3]);
            }
        }
        Self {
            rect,
            n_samples: n,
            data,
        }
    }

    /// The values of sample `s` as a rect-sized RGB crop.
    pub fn sample_crop(&self, s: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.rect.pixels() * 3);
        for p in 0..self.rect.pixels() {
            let i = (p * self.n_samples + s) * 3;
            out.extend_from_slice(&self.data[i..i + 3]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_covers_the_image_once() {
        let g = Rect::grid(70, 33, 16);
        assert_eq!(g.len(), 5 * 3);
        assert_eq!(g.iter().map(Rect::pixels).sum::<usize>(), 70 * 33);
        assert_eq!(
            g.last().unwrap(),
            &Rect {
                x: 64,
                y: 32,
                width: 6,
                height: 1
            }
        );
    }

    #[test]
    fn out_of_bounds_tiles_are_errors() {
        assert!(Rect {
            x: 10,
            y: 0,
            width: 7,
            height: 1
        }
        .check_within(16, 16)
        .is_err());
        assert!(Rect {
            x: usize::MAX,
            y: 0,
            width: 7,
            height: 1
        }
        .check_within(16, 16)
        .is_err());
        assert!(Rect {
            x: 0,
            y: 0,
            width: 0,
            height: 1
        }
        .check_within(16, 16)
        .is_err());
        assert!(Rect {
            x: 9,
            y: 15,
            width: 7,
            height: 1
        }
        .check_within(16, 16)
        .is_ok());
    }

    #[test]
    fn transposition_round_trips() {
        let rect = Rect {
            x: 0,
            y: 0,
            width: 2,
            height: 2,
        };
        let crops: Vec<Vec<f32>> = (0..3)
            .map(|s| (0..12).map(|i| (s * 100 + i) as f32).collect())
            .collect();
        let t = TileSamples::from_pair_crops(rect, &crops);
        assert_eq!(t.data[(3 * 3 + 2) * 3 + 1], 210.0, "pixel 3, sample 2, green");
        for s in 0..3 {
            assert_eq!(t.sample_crop(s), crops[s]);
        }
    }
}
