//! Slice archives: the initial measurement of SPEC §4 as images.
//!
//! A slice archive is a zip file or folder of images named like UBO2003
//! archives (`[tv{θv}_pv{φv}/]tl{θi} pl{φi} tv{θv} pv{φv}.jpg|exr`, whole
//! degrees), holding one image for each of the 184 distinct direction pairs
//! `btf slice-directions` lists (θ ∈ {30°, 75°}, φ in 15° steps; the axial
//! and diagonal slices share their k = 0 and k = 12 images). Extra images
//! are ignored. Each slice value is the image's mean luminance
//! (Rec. 709: 0.2126 R + 0.7152 G + 0.0722 B) in linear units.

use std::path::Path;

use planner::sampling::slices::{slice_directions, SliceSet};
use planner::Layout;

use crate::archive::BtfArchive;
use crate::error::{BtfError, Result};
use crate::source::PairImages;

/// The directions that appear in slices: two rings of 24 azimuths.
pub fn slice_layout() -> Layout {
    Layout::from_ring_spec("slices", &[(30.0, 24), (75.0, 24)]).expect("valid ring spec")
}

/// Mean Rec. 709 luminance of a linear RGB image.
pub fn mean_luminance(data: &[f32]) -> f64 {
    let n = (data.len() / 3).max(1) as f64;
    data.chunks_exact(3)
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .sum::<f64>()
        / n
}

/// Reads a slice archive into slices of mean luminance.
pub fn read_slice_archive(path: &Path) -> Result<SliceSet> {
    let layout = slice_layout();
    let archive = BtfArchive::open(path, Some(layout.clone()))?;
    let mut values = Vec::new();
    for d in slice_directions() {
        let l = layout
            .find(d.theta_i, d.phi_i)
            .expect("slice directions are in the slice layout");
        let v = layout
            .find(d.theta_v, d.phi_v)
            .expect("slice directions are in the slice layout");
        values.push(mean_luminance(&archive.read_image(l, v)?.data));
    }
    SliceSet::from_values(&values).map_err(BtfError::from)
}

/// The mean-luminance HU ABRDF image of a full BTF (`n × n`, light
/// major), image by image: from an archive nothing but one image per
/// thread is held.
pub fn mean_luminance_hu(source: &impl PairImages) -> Result<Vec<f64>> {
    use rayon::prelude::*;
    let n = source.layout().len();
    source.require_all_pairs()?;
    let pairs: Vec<(usize, usize)> = (0..n).flat_map(|l| (0..n).map(move |v| (l, v))).collect();
    pairs
        .par_iter()
        .map(|&(l, v)| source.pair_image(l, v).map(|img| mean_luminance(&img)))
        .collect()
}

/// The slices of a full BTF (simulated measurement: an archive of every
/// pair, or the truth in memory), cut from its mean-luminance ABRDF.
pub fn cut_slices(source: &impl PairImages) -> Result<SliceSet> {
    let n = source.layout().len();
    let hu = planner::AbrdfImage::new(n, n, mean_luminance_hu(source)?)?;
    SliceSet::cut_from_hu(&hu, source.layout()).map_err(BtfError::from)
}
