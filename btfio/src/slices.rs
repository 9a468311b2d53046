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

/// The slices of a full BTF (simulated measurement: an archive, or the
/// truth in memory), cut from its mean-luminance ABRDF. Only the pairs the
/// cut reads ([`SliceSet::pairs_to_cut`], 2–4 ring pairs per slice
/// direction) are decoded, and only they must be present; the slices are
/// the same as from the whole mean-luminance image.
pub fn cut_slices(source: &impl PairImages) -> Result<SliceSet> {
    use rayon::prelude::*;
    let layout = source.layout();
    let n = layout.len();
    let pairs = SliceSet::pairs_to_cut(layout)?;
    source.require_pairs(&pairs)?;
    let values: Vec<f64> = pairs
        .par_iter()
        .map(|&(l, v)| source.pair_image(l, v).map(|img| mean_luminance(&img)))
        .collect::<Result<_>>()?;
    let mut hu = vec![0.0; n * n];
    for (&(l, v), x) in pairs.iter().zip(values) {
        hu[l * n + v] = x;
    }
    let hu = planner::AbrdfImage::new(n, n, hu)?;
    SliceSet::cut_from_hu(&hu, layout).map_err(BtfError::from)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{SynthMaterial, SyntheticBtf};
    use crate::FullBtf;
    use std::borrow::Cow;

    /// A source holding only some pairs of a BTF (like an archive of a few
    /// images); any other pair is missing.
    struct Partial<'a> {
        full: &'a FullBtf,
        pairs: std::collections::BTreeSet<(usize, usize)>,
    }

    impl PairImages for Partial<'_> {
        fn layout(&self) -> &Layout {
            &self.full.layout
        }
        fn has_pair(&self, l: usize, v: usize) -> bool {
            self.pairs.contains(&(l, v))
        }
        fn pair_image(&self, l: usize, v: usize) -> Result<Cow<'_, [f32]>> {
            assert!(self.has_pair(l, v), "pair ({l}, {v}) read but not held");
            Ok(Cow::Borrowed(self.full.pair_slice(l, v)))
        }
        fn require_all_pairs(&self) -> Result<()> {
            unreachable!("the cut needs only its pairs")
        }
        fn require_pairs(&self, pairs: &[(usize, usize)]) -> Result<()> {
            match pairs.iter().find(|p| !self.pairs.contains(p)) {
                None => Ok(()),
                Some(&(light, view)) => Err(BtfError::Missing {
                    archive: "partial".into(),
                    light,
                    view,
                    expected: String::new(),
                }),
            }
        }
    }

    #[test]
    fn the_cut_reads_only_its_pairs_and_equals_the_cut_of_the_whole_image() {
        let layout = Layout::ubo2003();
        let full = FullBtf::from_synth(&SyntheticBtf::new(SynthMaterial::Sharp.params(2, 3), layout.clone())).unwrap();
        let n = layout.len();
        let whole = SliceSet::cut_from_hu(
            &planner::AbrdfImage::new(n, n, mean_luminance_hu(&full).unwrap()).unwrap(),
            &layout,
        )
        .unwrap();
        let needed = SliceSet::pairs_to_cut(&layout).unwrap();
        assert!(needed.len() < n * n / 10, "{} pairs", needed.len());
        let partial = Partial {
            full: &full,
            pairs: needed.iter().copied().collect(),
        };
        let cut = cut_slices(&partial).unwrap();
        assert_eq!(cut, whole);
        assert_eq!(cut_slices(&full).unwrap(), whole);
        // One needed pair missing: an error naming it.
        let mut fewer = partial.pairs.clone();
        let gone = needed[needed.len() / 2];
        fewer.remove(&gone);
        let e = cut_slices(&Partial {
            full: &full,
            pairs: fewer,
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains(&format!("light {}, view {}", gone.0, gone.1)), "{e}");
    }
}
