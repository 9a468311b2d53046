//! A BTF larger than memory held as half floats in an anonymous file, for
//! the cluster's export. Each tile is one block of the file, laid out
//! view-major (`[view][light][y][x][rgb]`), so that a band of views of one
//! tile is one contiguous read. The writer goes view by view
//! ([`crate::write_btf_views`]): before a band of views is written, the band
//! is read from every tile at once (one read per tile) and assembled into
//! full images in memory.
//!
//! Why not [`crate::SpilledBtf`]: the tiles are half-float EXRs, so halves
//! lose nothing and the file is half the size of an `f32` spill, and a
//! band read replaces one small read per tile per image (16 reads of a few
//! KiB per image at 128² px). Measured on the export of a 128² px BTF in
//! docs/results/2026-12-17-cluster-path.md.

use std::borrow::Cow;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::RwLock;

use half::f16;
use half::slice::HalfFloatSliceExt;
use planner::Layout;
use rayon::prelude::*;

use crate::error::{BtfError, Result};
use crate::source::PairImages;
use crate::{Rect, RgbImage};

fn spill_err(dir: &Path, reason: impl std::fmt::Display) -> BtfError {
    BtfError::Write {
        path: dir.to_path_buf(),
        reason: format!("spill file for a BTF larger than --max-memory-gib: {reason}"),
    }
}

/// Views `v0..v1` assembled into full images, `[view − v0][light][y][x][rgb]`.
struct LoadedBand {
    v0: usize,
    v1: usize,
    halves: Vec<f16>,
}

/// A whole BTF on disk as half floats, written tile by tile (pair-major, the
/// cluster's tile order), read a band of views at a time.
pub struct HalfViewSpill {
    /// The direction layout; n² pairs.
    pub layout: Layout,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    file: File,
    dir: PathBuf,
    rects: Vec<Rect>,
    offsets: Vec<u64>,
    band: RwLock<Option<LoadedBand>>,
}

impl HalfViewSpill {
    /// An all-zero BTF of `width × height` px in an anonymous file in `dir`,
    /// written by the tiles `rects` (which must cover the image once).
    pub fn create_in(dir: &Path, layout: Layout, width: usize, height: usize, rects: Vec<Rect>) -> Result<Self> {
        crate::spill::check_cover(dir, width, height, &rects)?;
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        std::fs::create_dir_all(dir).map_err(|e| spill_err(dir, e))?;
        let file = tempfile::tempfile_in(dir).map_err(|e| spill_err(dir, e))?;
        let np = (layout.len() * layout.len()) as u64;
        let mut offsets = Vec::with_capacity(rects.len());
        let mut end = 0u64;
        for r in &rects {
            offsets.push(end);
            end += r.pixels() as u64 * np * 6;
        }
        // Sized up front (sparse): a full disk shows as a write error naming
        // the folder.
        file.set_len(end).map_err(|e| spill_err(dir, e))?;
        Ok(Self {
            layout,
            width,
            height,
            file,
            dir: dir.to_path_buf(),
            rects,
            offsets,
            band: RwLock::new(None),
        })
    }

    /// Number of (light, view) pairs: n².
    pub fn n_pairs(&self) -> usize {
        self.layout.len() * self.layout.len()
    }

    fn index_of(&self, rect: Rect) -> Result<usize> {
        self.rects
            .iter()
            .position(|r| *r == rect)
            .ok_or_else(|| spill_err(&self.dir, format!("tile {rect} is not one of the spill's tiles")))
    }

    /// Writes a tile stored pair-major (`[pair][y][x][rgb]`, pair = light ×
    /// n + view, the cluster's tile EXR order), view-major.
    pub fn write_pair_major_tile(&self, rect: Rect, values: &[f16]) -> Result<()> {
        let t = self.index_of(rect)?;
        let (n, crop) = (self.layout.len(), rect.pixels() * 3);
        assert_eq!(values.len(), crop * n * n, "tile output size");
        let mut bytes = vec![0u8; values.len() * 2];
        bytes
            .par_chunks_mut((crop * 2).max(1))
            .enumerate()
            .for_each(|(q, out)| {
                // Slot q = view × n + light holds pair light × n + view.
                let p = (q % n) * n + q / n;
                for (d, h) in out.chunks_exact_mut(2).zip(&values[p * crop..(p + 1) * crop]) {
                    d.copy_from_slice(&h.to_bits().to_le_bytes());
                }
            });
        self.file
            .write_all_at(&bytes, self.offsets[t])
            .map_err(|e| spill_err(&self.dir, format!("tile {rect}: {e}")))
    }

    /// How many views a band holds under `budget` bytes: a band and the
    /// tiles' reads of it, both halves. 0 when one view does not fit (over
    /// ~525² px for 81 directions at a quarter of 1 GiB): then no band is
    /// loaded and every image is read from the file, one read per tile.
    pub fn views_per_band(&self, budget: u64) -> usize {
        let per_view = (self.layout.len() * self.width * self.height * 6 * 2) as u64;
        ((budget / per_view.max(1)) as usize).min(self.layout.len())
    }

    /// Reads views `v0..v1` of every tile (one read per tile, in parallel)
    /// and assembles them into full images, replacing the band held.
    pub fn load_views(&self, v0: usize, v1: usize) -> Result<()> {
        let n = self.layout.len();
        assert!(v0 < v1 && v1 <= n, "views {v0}..{v1} of {n}");
        let mut held = self.band.write().unwrap_or_else(|e| e.into_inner());
        // The old band goes first: its memory is the new band's.
        *held = None;
        let reads: Vec<Vec<f16>> = self
            .rects
            .par_iter()
            .enumerate()
            .map(|(t, r)| {
                let crop = r.pixels() * 3;
                let mut halves = vec![f16::ZERO; (v1 - v0) * n * crop];
                let at = self.offsets[t] + (v0 * n * crop * 2) as u64;
                read_halves(&self.file, at, &mut halves)
                    .map_err(|e| spill_err(&self.dir, format!("tile {r}, views {v0}..{v1}: {e}")))?;
                Ok(halves)
            })
            .collect::<Result<_>>()?;
        let image = self.width * self.height * 3;
        let mut halves = vec![f16::ZERO; (v1 - v0) * n * image];
        halves.par_chunks_mut(image.max(1)).enumerate().for_each(|(slot, out)| {
            for (r, tile) in self.rects.iter().zip(&reads) {
                let crop = r.pixels() * 3;
                let src = &tile[slot * crop..(slot + 1) * crop];
                for row in 0..r.height {
                    let dst = ((r.y + row) * self.width + r.x) * 3;
                    out[dst..dst + r.width * 3].copy_from_slice(&src[row * r.width * 3..(row + 1) * r.width * 3]);
                }
            }
        });
        *held = Some(LoadedBand { v0, v1, halves });
        Ok(())
    }

    /// Makes sure the band held holds `view`: if not, loads views `view ..
    /// view + per_band` (fewer at the end). With `per_band` 0 (a view does
    /// not fit, [`Self::views_per_band`]) nothing is loaded.
    pub fn ensure_view(&self, view: usize, per_band: usize) -> Result<()> {
        let held = {
            let band = self.band.read().unwrap_or_else(|e| e.into_inner());
            band.as_ref().is_some_and(|b| (b.v0..b.v1).contains(&view))
        };
        if per_band == 0 || held {
            return Ok(());
        }
        self.load_views(view, (view + per_band).min(self.layout.len()))
    }

    /// The image of pair (light, view): from the band held when it holds the
    /// view, else read from every tile (one small read each).
    pub fn image(&self, light: usize, view: usize) -> Result<RgbImage> {
        let n = self.layout.len();
        let size = self.width * self.height * 3;
        let mut data = vec![0f32; size];
        {
            let held = self.band.read().unwrap_or_else(|e| e.into_inner());
            if let Some(b) = held.as_ref().filter(|b| (b.v0..b.v1).contains(&view)) {
                let slot = (view - b.v0) * n + light;
                b.halves[slot * size..(slot + 1) * size].convert_to_f32_slice(&mut data);
                return Ok(self.rgb(data));
            }
        }
        let q = view * n + light;
        for (t, r) in self.rects.iter().enumerate() {
            let crop = r.pixels() * 3;
            let mut halves = vec![f16::ZERO; crop];
            read_halves(&self.file, self.offsets[t] + (q * crop * 2) as u64, &mut halves)
                .map_err(|e| spill_err(&self.dir, format!("tile {r}, pair ({light}, {view}): {e}")))?;
            for row in 0..r.height {
                let dst = ((r.y + row) * self.width + r.x) * 3;
                halves[row * r.width * 3..(row + 1) * r.width * 3]
                    .convert_to_f32_slice(&mut data[dst..dst + r.width * 3]);
            }
        }
        Ok(self.rgb(data))
    }

    fn rgb(&self, data: Vec<f32>) -> RgbImage {
        RgbImage {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

/// Reads `out.len()` halves at byte offset `at`.
fn read_halves(file: &File, at: u64, out: &mut [f16]) -> std::io::Result<()> {
    let mut bytes = vec![0u8; out.len() * 2];
    file.read_exact_at(&mut bytes, at)?;
    for (h, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
        *h = f16::from_bits(u16::from_le_bytes([b[0], b[1]]));
    }
    Ok(())
}

impl PairImages for HalfViewSpill {
    fn layout(&self) -> &Layout {
        &self.layout
    }
    fn image_size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    fn has_pair(&self, light: usize, view: usize) -> bool {
        light < self.layout.len() && view < self.layout.len()
    }
    fn pair_image(&self, light: usize, view: usize) -> Result<Cow<'_, [f32]>> {
        Ok(Cow::Owned(self.image(light, view)?.data))
    }
    fn require_all_pairs(&self) -> Result<()> {
        Ok(())
    }
    fn require_pairs(&self, _pairs: &[(usize, usize)]) -> Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FullBtf;

    /// Every image out equals the BTF in memory, from a band and from the
    /// file, for bands of one view, of several and of all.
    #[test]
    fn half_view_spill_equals_the_btf_in_memory() {
        let layout = Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)]).unwrap();
        let (w, h) = (7, 5);
        let mut full = FullBtf::zeros(layout, w, h, u64::MAX).unwrap();
        for (i, v) in full.data.iter_mut().enumerate() {
            // Half floats, as a tile EXR holds.
            *v = f16::from_f32((i % 1009) as f32 * 0.37 - 3.0).to_f32();
        }
        let (n, np) = (full.layout.len(), full.n_pairs());
        let rects = Rect::grid(w, h, 3);
        let dir = tempfile::tempdir().unwrap();
        let spill = HalfViewSpill::create_in(dir.path(), full.layout.clone(), w, h, rects.clone()).unwrap();
        for &r in &rects {
            let mut pair_major = Vec::with_capacity(r.pixels() * np * 3);
            for p in 0..np {
                pair_major.extend(r.crop(&full.image(p / n, p % n)).into_iter().map(f16::from_f32));
            }
            spill.write_pair_major_tile(r, &pair_major).unwrap();
        }
        for (l, v) in [(0, 0), (3, 14), (14, 3), (9, 9)] {
            assert_eq!(
                spill.image(l, v).unwrap().data,
                full.pair_slice(l, v),
                "file ({l}, {v})"
            );
        }
        for per_band in [1, 4, n] {
            for v0 in (0..n).step_by(per_band) {
                let v1 = (v0 + per_band).min(n);
                spill.load_views(v0, v1).unwrap();
                for v in v0..v1 {
                    for l in 0..n {
                        assert_eq!(
                            spill.image(l, v).unwrap().data,
                            full.pair_slice(l, v),
                            "band ({l}, {v})"
                        );
                    }
                }
                // A view outside the band still reads, from the file.
                let other = (v1 % n, (v0 + n - 1) % n);
                assert_eq!(
                    spill.image(other.0, other.1).unwrap().data,
                    full.pair_slice(other.0, other.1)
                );
            }
        }
        assert!(spill.views_per_band(0) == 0 && spill.views_per_band(u64::MAX) == n);
        // As the writer asks, view by view: every image from a band.
        for v in 0..n {
            spill.ensure_view(v, 4).unwrap();
            for l in 0..n {
                assert_eq!(
                    spill.image(l, v).unwrap().data,
                    full.pair_slice(l, v),
                    "ensured ({l}, {v})"
                );
            }
        }
        let e = HalfViewSpill::create_in(dir.path(), full.layout.clone(), w, h, rects[1..].to_vec())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("cover"), "{e}");
    }
}
