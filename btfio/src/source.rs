//! One source of per-pair images for everything that measures pairs of a
//! BTF: an archive on disk (read image by image) or a BTF in memory
//! ([`crate::FullBtf`]). Slice cutting ([`crate::slices::cut_slices`]) and
//! the adaptive planner's measurements ([`crate::measured`]) are written
//! once against it, so a simulated measurement (from the truth in memory)
//! and a rig's (from its images) go through the same code.

use std::borrow::Cow;

use planner::Layout;

use crate::archive::BtfArchive;
use crate::error::Result;
use crate::full::FullBtf;

/// Images by direction pair (light, view), linear RGB `f32`, pixel-major.
pub trait PairImages: Sync {
    /// The directions the pairs index.
    fn layout(&self) -> &Layout;
    /// Width and height of every image, in pixels.
    fn image_size(&self) -> (usize, usize);
    /// Whether the source holds the image of this pair.
    fn has_pair(&self, light: usize, view: usize) -> bool;
    /// The image of one pair; an error names the entry or pair.
    fn pair_image(&self, light: usize, view: usize) -> Result<Cow<'_, [f32]>>;
    /// Every pair is present (an error names the first missing one).
    fn require_all_pairs(&self) -> Result<()>;
    /// These pairs are present (an error names the first missing one).
    fn require_pairs(&self, pairs: &[(usize, usize)]) -> Result<()>;
}

impl PairImages for BtfArchive {
    fn layout(&self) -> &Layout {
        BtfArchive::layout(self)
    }
    fn image_size(&self) -> (usize, usize) {
        BtfArchive::image_size(self)
    }
    fn has_pair(&self, light: usize, view: usize) -> bool {
        BtfArchive::has_pair(self, light, view)
    }
    fn pair_image(&self, light: usize, view: usize) -> Result<Cow<'_, [f32]>> {
        Ok(Cow::Owned(self.read_image(light, view)?.data))
    }
    fn require_all_pairs(&self) -> Result<()> {
        let n = BtfArchive::layout(self).len();
        let pairs: Vec<(usize, usize)> = (0..n).flat_map(|l| (0..n).map(move |v| (l, v))).collect();
        BtfArchive::require_pairs(self, &pairs)
    }
    fn require_pairs(&self, pairs: &[(usize, usize)]) -> Result<()> {
        BtfArchive::require_pairs(self, pairs)
    }
}

impl PairImages for FullBtf {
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
        Ok(Cow::Borrowed(self.pair_slice(light, view)))
    }
    fn require_all_pairs(&self) -> Result<()> {
        Ok(())
    }
    fn require_pairs(&self, _pairs: &[(usize, usize)]) -> Result<()> {
        Ok(())
    }
}
