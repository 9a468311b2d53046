//! BTFs larger than memory, held in an anonymous file on disk: the output
//! of a reconstruction streams through one ([`SpilledBtf`], written tile
//! by tile, read pair by pair; an export's goes through
//! [`crate::HalfViewSpill`]), and its planned images
//! through another ([`SpilledSamples`], written image by image, read tile
//! by tile). Each tile is one block of the file, laid out item-major
//! (`[item][y][x][rgb]`, an item being a pair or a sample), so one item of
//! one tile is one contiguous read or write. Memory is then a tile and a
//! few images, whatever the BTF's size; the file is removed when the value
//! is dropped (or the process ends).

use std::borrow::Cow;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use planner::Layout;
use rayon::prelude::*;

use crate::error::{BtfError, Result};
use crate::source::PairImages;
use crate::{Rect, RgbImage, TileSamples};

/// Whether an output BTF goes through a file on disk under a memory
/// budget of `budget` bytes: when it takes more than half of it (the rest
/// is for the planned images, a tile and the encoders).
pub fn must_spill(layout: &Layout, width: usize, height: usize, budget: u64) -> bool {
    crate::FullBtf::bytes_for(layout, width, height) > budget / 2
}

/// Where an output too large for memory is spilled: beside it, on the
/// disk that has to hold it anyway.
pub fn spill_dir_for(output: &Path) -> PathBuf {
    match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Every pixel in exactly one of `rects` (a manifest's tiles are checked
/// here too: a gap would export as zeros).
pub(crate) fn check_cover(dir: &Path, width: usize, height: usize, rects: &[Rect]) -> Result<()> {
    let mut covered = vec![false; width * height];
    for r in rects {
        r.check_within(width, height)?;
        for y in r.y..r.y + r.height {
            for c in &mut covered[y * width + r.x..y * width + r.x + r.width] {
                if std::mem::replace(c, true) {
                    return Err(spill_err(dir, format!("tile {r} overlaps another tile")));
                }
            }
        }
    }
    let n_covered = covered.iter().filter(|c| **c).count();
    if n_covered != width * height {
        return Err(spill_err(
            dir,
            format!(
                "its {} tiles cover {n_covered} px of a {width}×{height} px image",
                rects.len()
            ),
        ));
    }
    Ok(())
}

/// How a spill file stores values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpillPrecision {
    /// As computed (4 bytes a value).
    F32,
    /// As a half-float EXR writer will store them (2 bytes a value; half
    /// the file and its disk traffic). Read back, every value gives the
    /// writer the same half bits and the same clamp count as the f32 would
    /// (beyond ±65504 is kept as ±∞, NaN as NaN: the writer clamps and
    /// counts both), so the EXR output is byte-identical. Only for outputs
    /// that are written as half EXRs and nothing else.
    HalfForExr,
}

impl SpillPrecision {
    /// The name reports use: `f32` or `half`.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::HalfForExr => "half",
        }
    }

    fn bytes(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::HalfForExr => 2,
        }
    }

    /// `values` as stored, little-endian, into `bytes` (of the matching length).
    fn encode(self, values: &[f32], bytes: &mut [u8]) {
        match self {
            Self::F32 => {
                for (d, v) in bytes.chunks_exact_mut(4).zip(values) {
                    d.copy_from_slice(&v.to_le_bytes());
                }
            }
            Self::HalfForExr => {
                for (d, &v) in bytes.chunks_exact_mut(2).zip(values) {
                    // f16::from_f32 would round 65505..65519 down to 65504,
                    // which the writer would then not count as clamped.
                    let kept = if v.abs() > crate::codec::HALF_MAX {
                        f32::INFINITY.copysign(v)
                    } else {
                        v
                    };
                    d.copy_from_slice(&half::f16::from_f32(kept).to_bits().to_le_bytes());
                }
            }
        }
    }

    /// Stored bytes back to f32.
    fn decode(self, bytes: &[u8], out: &mut [f32]) {
        match self {
            Self::F32 => {
                for (v, b) in out.iter_mut().zip(bytes.chunks_exact(4)) {
                    *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
            Self::HalfForExr => {
                for (v, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
                    *v = half::f16::from_bits(u16::from_le_bytes([b[0], b[1]])).to_f32();
                }
            }
        }
    }
}

/// An anonymous file of tile blocks, each `items × rect.pixels() × 3` values.
struct TileBlocks {
    file: File,
    dir: PathBuf,
    rects: Vec<Rect>,
    offsets: Vec<u64>,
    items: usize,
    precision: SpillPrecision,
}

fn spill_err(dir: &Path, reason: impl std::fmt::Display) -> BtfError {
    BtfError::Write {
        path: dir.to_path_buf(),
        reason: format!("spill file for a BTF larger than --max-memory-gib: {reason}"),
    }
}

impl TileBlocks {
    fn create(dir: &Path, rects: Vec<Rect>, items: usize, precision: SpillPrecision) -> Result<Self> {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        std::fs::create_dir_all(dir).map_err(|e| spill_err(dir, e))?;
        let file = tempfile::tempfile_in(dir).map_err(|e| spill_err(dir, e))?;
        let mut offsets = Vec::with_capacity(rects.len());
        let mut end = 0u64;
        for r in &rects {
            offsets.push(end);
            end += (r.pixels() * items * 3 * precision.bytes()) as u64;
        }
        // Sized up front (sparse): blocks never written read as zeros, as a
        // BTF in memory starts. A full disk shows as a write error naming
        // the folder.
        file.set_len(end).map_err(|e| spill_err(dir, e))?;
        Ok(Self {
            file,
            dir: dir.to_path_buf(),
            rects,
            offsets,
            items,
            precision,
        })
    }

    fn index_of(&self, rect: Rect) -> Result<usize> {
        self.rects
            .iter()
            .position(|r| *r == rect)
            .ok_or_else(|| spill_err(&self.dir, format!("tile {rect} is not one of the spill's tiles")))
    }

    /// Writes the crops of items `first..` (item-major, each rect-sized) of tile `t`.
    fn write_items(&self, t: usize, first: usize, values: &[f32]) -> Result<()> {
        let crop = self.rects[t].pixels() * 3;
        debug_assert!(values.len().is_multiple_of(crop.max(1)) && first + values.len() / crop.max(1) <= self.items);
        let b = self.precision.bytes();
        let mut bytes = vec![0u8; values.len() * b];
        self.precision.encode(values, &mut bytes);
        self.file
            .write_all_at(&bytes, self.offsets[t] + (first * crop * b) as u64)
            .map_err(|e| spill_err(&self.dir, e))
    }

    /// Reads the crops of items `first..first + count` of tile `t`.
    fn read_items(&self, t: usize, first: usize, count: usize) -> Result<Vec<f32>> {
        let crop = self.rects[t].pixels() * 3;
        let b = self.precision.bytes();
        let mut bytes = vec![0u8; count * crop * b];
        self.file
            .read_exact_at(&mut bytes, self.offsets[t] + (first * crop * b) as u64)
            .map_err(|e| spill_err(&self.dir, e))?;
        let mut out = vec![0f32; count * crop];
        self.precision.decode(&bytes, &mut out);
        Ok(out)
    }
}

/// A whole BTF on disk: what [`crate::FullBtf`] holds in memory, for
/// outputs larger than memory. Written tile by tile (pixel-major, the
/// reconstruction's operator output), read image by
/// image through [`PairImages`], e.g. by [`crate::write_btf_with`].
pub struct SpilledBtf {
    /// The direction layout; n² pairs.
    pub layout: Layout,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    blocks: TileBlocks,
}

impl SpilledBtf {
    /// An all-zero BTF of `width × height` px in an anonymous file in
    /// `dir`, written by the tiles `rects` (which must cover the image).
    pub fn create_in(dir: &Path, layout: Layout, width: usize, height: usize, rects: Vec<Rect>) -> Result<Self> {
        Self::create_with(dir, layout, width, height, rects, SpillPrecision::F32)
    }

    /// [`Self::create_in`], storing values at `precision`.
    pub fn create_with(
        dir: &Path,
        layout: Layout,
        width: usize,
        height: usize,
        rects: Vec<Rect>,
        precision: SpillPrecision,
    ) -> Result<Self> {
        let n = layout.len();
        check_cover(dir, width, height, &rects)?;
        Ok(Self {
            blocks: TileBlocks::create(dir, rects, n * n, precision)?,
            layout,
            width,
            height,
        })
    }

    /// Number of (light, view) pairs: n².
    pub fn n_pairs(&self) -> usize {
        self.layout.len() * self.layout.len()
    }

    /// Number of pixels per image.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// Writes pixels `first..` (row-major within the tile) of a
    /// reconstructed tile, pixel-major (`[pixel][pair][rgb]`, the
    /// operator's output; what [`crate::FullBtf::scatter_tile`] takes for
    /// a whole tile).
    pub fn write_pixel_major(&self, rect: Rect, first: usize, values: &[f32]) -> Result<()> {
        let t = self.blocks.index_of(rect)?;
        let (np, tile_px) = (self.n_pairs(), rect.pixels());
        let px = values.len() / (np * 3).max(1);
        assert!(values.len() == px * np * 3 && first + px <= tile_px, "tile output size");
        // Bands of 64 pairs transposed at once, in parallel: each pixel's
        // 64 pairs are one contiguous read, each pair's pixels one write.
        const BAND: usize = 64;
        (0..np.div_ceil(BAND)).into_par_iter().try_for_each(|b| -> Result<()> {
            let (p0, p1) = (b * BAND, ((b + 1) * BAND).min(np));
            let n = p1 - p0;
            let mut band = vec![0f32; n * px * 3];
            for i in 0..px {
                let src = &values[(i * np + p0) * 3..(i * np + p1) * 3];
                for k in 0..n {
                    band[(k * px + i) * 3..(k * px + i) * 3 + 3].copy_from_slice(&src[k * 3..k * 3 + 3]);
                }
            }
            let precision = self.blocks.precision;
            let value_bytes = precision.bytes();
            let mut bytes = vec![0u8; px * 3 * value_bytes];
            for k in 0..n {
                precision.encode(&band[k * px * 3..(k + 1) * px * 3], &mut bytes);
                let at = self.blocks.offsets[t] + (((p0 + k) * tile_px + first) * 3 * value_bytes) as u64;
                self.blocks
                    .file
                    .write_all_at(&bytes, at)
                    .map_err(|e| spill_err(&self.blocks.dir, e))?;
            }
            Ok(())
        })
    }

    /// The image of pair (light, view), assembled from its tiles.
    pub fn image(&self, light: usize, view: usize) -> Result<RgbImage> {
        let p = light * self.layout.len() + view;
        let mut data = vec![0f32; self.pixels() * 3];
        for (t, r) in self.blocks.rects.iter().enumerate() {
            let crop = self.blocks.read_items(t, p, 1)?;
            for row in 0..r.height {
                let dst = ((r.y + row) * self.width + r.x) * 3;
                data[dst..dst + r.width * 3].copy_from_slice(&crop[row * r.width * 3..(row + 1) * r.width * 3]);
            }
        }
        Ok(RgbImage {
            width: self.width,
            height: self.height,
            data,
        })
    }
}

impl PairImages for SpilledBtf {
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

/// A whole BTF in memory, or (larger than the memory budget) on disk:
/// what a reconstruction writes out.
pub enum HeldBtf {
    /// In memory.
    Memory(crate::FullBtf),
    /// In a file on disk.
    Spilled(SpilledBtf),
}

impl HeldBtf {
    /// The direction layout.
    pub fn layout(&self) -> &Layout {
        match self {
            HeldBtf::Memory(m) => &m.layout,
            HeldBtf::Spilled(s) => &s.layout,
        }
    }
    /// Number of (light, view) pairs: n².
    pub fn n_pairs(&self) -> usize {
        self.layout().len() * self.layout().len()
    }
    /// Number of pixels per image.
    pub fn pixels(&self) -> usize {
        match self {
            HeldBtf::Memory(m) => m.pixels(),
            HeldBtf::Spilled(s) => s.pixels(),
        }
    }
    /// A copy of the image of pair (light, view).
    pub fn image(&self, light: usize, view: usize) -> Result<RgbImage> {
        match self {
            HeldBtf::Memory(m) => Ok(m.image(light, view)),
            HeldBtf::Spilled(s) => s.image(light, view),
        }
    }
}

/// The planned images of a reconstruction on disk, cut into tiles: each
/// image is decoded once (not once per tile), and a tile's samples are
/// one read.
pub struct SpilledSamples {
    blocks: TileBlocks,
}

impl SpilledSamples {
    /// Reads the images of `pairs` (in order; in parallel, one image per
    /// thread in memory) from `source` into a file in `dir`, cut into
    /// `rects`; `progress` is called once per image read.
    pub fn read(
        source: &impl PairImages,
        pairs: &[(usize, usize)],
        rects: Vec<Rect>,
        dir: &Path,
        progress: impl Fn() + Sync,
    ) -> Result<Self> {
        source.require_pairs(pairs)?;
        let (w, h) = source.image_size();
        for r in &rects {
            r.check_within(w, h)?;
        }
        let blocks = TileBlocks::create(dir, rects, pairs.len(), SpillPrecision::F32)?;
        pairs
            .par_iter()
            .enumerate()
            .try_for_each(|(s, &(l, v))| -> Result<()> {
                let img = RgbImage {
                    width: w,
                    height: h,
                    data: source.pair_image(l, v)?.into_owned(),
                };
                for (t, r) in blocks.rects.iter().enumerate() {
                    blocks.write_items(t, s, &r.crop(&img))?;
                }
                progress();
                Ok(())
            })?;
        Ok(Self { blocks })
    }

    /// The samples of one of the tiles, pixel-major (what the operator takes).
    pub fn tile(&self, rect: Rect) -> Result<TileSamples> {
        let t = self.blocks.index_of(rect)?;
        let n = self.blocks.items;
        Ok(TileSamples::from_sample_major(rect, &self.blocks.read_items(t, 0, n)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FullBtf;

    fn small() -> FullBtf {
        let layout = Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)]).unwrap();
        let (w, h) = (7, 5);
        let mut full = FullBtf::zeros(layout, w, h, u64::MAX).unwrap();
        for (i, v) in full.data.iter_mut().enumerate() {
            *v = (i % 1009) as f32 * 0.5 - 3.0;
        }
        full
    }

    /// Tiles in (in two parts each), every image out, equal to the BTF in memory.
    #[test]
    fn spilled_btf_equals_the_one_in_memory() {
        let full = small();
        let dir = tempfile::tempdir().unwrap();
        let rects = Rect::grid(full.width, full.height, 3);
        let np = full.n_pairs();
        {
            let spill =
                SpilledBtf::create_in(dir.path(), full.layout.clone(), full.width, full.height, rects.clone()).unwrap();
            for &r in &rects {
                let all: Vec<(usize, usize)> = (0..np)
                    .map(|p| (p / full.layout.len(), p % full.layout.len()))
                    .collect();
                let pixel_major = full.tile_samples(&all, r).data;
                // In two parts, as a streamed reconstruction writes a tile.
                let cut = r.pixels() / 2 * np * 3;
                spill.write_pixel_major(r, 0, &pixel_major[..cut]).unwrap();
                spill.write_pixel_major(r, r.pixels() / 2, &pixel_major[cut..]).unwrap();
            }
            for (l, v) in [(0, 0), (3, 17), (14, 14)] {
                assert_eq!(
                    spill.image(l, v).unwrap().data,
                    full.pair_slice(l, v),
                    "pair ({l}, {v})"
                );
            }
        }
        let e = SpilledBtf::create_in(dir.path(), full.layout.clone(), 7, 5, rects[1..].to_vec())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("cover"), "{e}");
        let mut overlapping = rects.clone();
        overlapping[1] = overlapping[0];
        let e = SpilledBtf::create_in(dir.path(), full.layout.clone(), 7, 5, overlapping)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("overlaps"), "{e}");
    }

    /// A half spill gives the EXR writer what the f32 one does: the same
    /// bytes and the same clamp count, extremes included (beyond the half
    /// range by a little and by a lot, ±∞, NaN, subnormals, rounding ties).
    #[test]
    fn a_half_spill_writes_the_same_exrs_as_an_f32_one() {
        let mut full = small();
        let extremes = [
            65504.0,
            65505.0,
            65519.0,
            65520.0,
            -70000.0,
            1e30,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            1e-8,
            -3e-6,
            1.0 + 1.0 / 4096.0,
            0.1,
            -0.0,
        ];
        for (v, e) in full.data.iter_mut().step_by(7).zip(extremes.iter().cycle()) {
            *v = *e;
        }
        let dir = tempfile::tempdir().unwrap();
        let rects = Rect::grid(full.width, full.height, 4);
        let np = full.n_pairs();
        let all: Vec<(usize, usize)> = (0..np)
            .map(|p| (p / full.layout.len(), p % full.layout.len()))
            .collect();
        let spill = |precision| {
            let s = SpilledBtf::create_with(
                dir.path(),
                full.layout.clone(),
                full.width,
                full.height,
                rects.clone(),
                precision,
            )
            .unwrap();
            for &r in &rects {
                s.write_pixel_major(r, 0, &full.tile_samples(&all, r).data).unwrap();
            }
            s
        };
        let (f32s, halves) = (spill(SpillPrecision::F32), spill(SpillPrecision::HalfForExr));
        let (mut clamped, mut images) = (0, 0);
        for l in 0..full.layout.len() {
            for v in 0..full.layout.len() {
                let (a, b) = (f32s.image(l, v).unwrap(), halves.image(l, v).unwrap());
                let (ea, ca) = crate::codec::encode_exr_half_with(&a, crate::codec::ExrCompression::None).unwrap();
                let (eb, cb) = crate::codec::encode_exr_half_with(&b, crate::codec::ExrCompression::None).unwrap();
                assert!(ea == eb, "pair ({l}, {v}): EXR bytes differ");
                assert_eq!(ca, cb, "pair ({l}, {v}): clamp counts differ");
                clamped += ca;
                images += 1;
            }
        }
        assert_eq!(images, np);
        assert!(clamped > 100, "the extremes were exercised: {clamped} clamped values");
    }

    #[test]
    fn spilled_samples_equal_the_tiles_in_memory() {
        let full = small();
        let dir = tempfile::tempdir().unwrap();
        let rects = Rect::grid(full.width, full.height, 4);
        let pairs = [(1, 2), (14, 3), (0, 0)];
        let count = std::sync::atomic::AtomicUsize::new(0);
        let s = SpilledSamples::read(&full, &pairs, rects.clone(), dir.path(), || {
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!(count.into_inner(), 3);
        for r in rects {
            assert_eq!(s.tile(r).unwrap(), full.tile_samples(&pairs, r));
        }
        assert!(s
            .tile(Rect {
                x: 1,
                y: 0,
                width: 2,
                height: 2
            })
            .is_err());
    }
}
