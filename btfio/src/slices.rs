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

/// Reads a slice archive into slices of mean luminance. The archive may
/// hold the slice directions themselves (`btf slice-directions`), or have
/// been measured on other directions with rings at θ = 30° and 75° (a
/// UBO2003 rig's 12 azimuths at 30°, say): each slice value is then
/// interpolated in azimuth along its ring from the measured neighbours,
/// with the weights a full archive's slices are cut with
/// ([`SliceSet::cut_weights`]), and a warning says which slice directions
/// were interpolated. A pair the interpolation needs and the archive lacks
/// is an error naming its image and the slice direction it is for.
pub fn read_slice_archive(path: &Path) -> Result<SliceSet> {
    let archive = BtfArchive::open_named_directions(path)?;
    let layout = archive.layout();
    let weights = SliceSet::cut_weights(layout).map_err(|e| BtfError::NotAnArchive {
        path: path.to_path_buf(),
        reason: format!("not a slice archive: {e}"),
    })?;
    let directions = slice_directions();
    // Every pair with a weight must be there; name the first one missing.
    let mut missing: Vec<((usize, usize), String)> = Vec::new();
    for (d, w) in directions.iter().zip(&weights) {
        for &((l, v), x) in w {
            if x > 0.0 && !archive.has_pair(l, v) && !missing.iter().any(|(p, _)| *p == (l, v)) {
                missing.push(((l, v), slice_image_name(d)));
            }
        }
    }
    if let Some(((l, v), direction)) = missing.first() {
        let entry = crate::naming::pair_entry_name(layout, *l, *v, "x");
        let entry = entry.rsplit('/').next().unwrap_or_default().trim_end_matches(".x");
        return Err(BtfError::SliceImageMissing {
            archive: path.to_path_buf(),
            entry: entry.to_string(),
            direction: direction.clone(),
            more: missing.len() - 1,
        });
    }
    let interpolated: Vec<String> = directions
        .iter()
        .zip(&weights)
        .filter(|(_, w)| w.iter().filter(|(_, x)| *x > 0.0).count() > 1)
        .map(|(d, _)| slice_image_name(d))
        .collect();
    if !interpolated.is_empty() {
        tracing::warn!(
            archive = %path.display(),
            "{} of {} slice directions are not measured and are interpolated in azimuth from their ring neighbours \
             (first: {})",
            interpolated.len(),
            directions.len(),
            interpolated.iter().take(3).cloned().collect::<Vec<_>>().join(", ")
        );
    }
    let mut luminance = std::collections::HashMap::new();
    let mut values = Vec::with_capacity(directions.len());
    for w in &weights {
        let mut value = 0.0;
        for &((l, v), x) in w.iter().filter(|(_, x)| *x > 0.0) {
            let y = match luminance.get(&(l, v)) {
                Some(&y) => y,
                None => {
                    let y = mean_luminance(&archive.read_image(l, v)?.data);
                    luminance.insert((l, v), y);
                    y
                }
            };
            value += x * y;
        }
        values.push(value);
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

/// The name of a slice direction's image in a slice archive (as `btf
/// slice-directions` lists it), without extension.
pub fn slice_image_name(d: &planner::sampling::slices::SliceDirection) -> String {
    format!(
        "tl{:03} pl{:03} tv{:03} pv{:03}",
        d.theta_i.round() as u32,
        d.phi_i.round() as u32,
        d.theta_v.round() as u32,
        d.phi_v.round() as u32
    )
}

/// Writes the slice archive of a full BTF (simulated measurement): one
/// half-float EXR per distinct slice direction, in a zip, each the
/// interpolation of the full BTF's images with the weights the slice cut
/// uses ([`SliceSet::cut_weights`]; on UBO2003 half the 30° ring's slice
/// directions lie between two measured azimuths). `plan --slices` reads it.
/// Returns the number of images.
pub fn write_slice_archive(source: &impl PairImages, out: &Path) -> Result<usize> {
    use rayon::prelude::*;
    use std::io::Write;
    let layout = source.layout();
    let weights = SliceSet::cut_weights(layout)?;
    let pairs = SliceSet::pairs_to_cut(layout)?;
    source.require_pairs(&pairs)?;
    let mut jobs: Vec<(String, &planner::sampling::slices::CutWeights)> = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (d, w) in slice_directions().iter().zip(&weights) {
        let name = slice_image_name(d);
        if seen.insert(name.clone()) {
            jobs.push((name, w));
        }
    }
    let write_err = |reason: String| BtfError::Write {
        path: out.to_path_buf(),
        reason,
    };
    let encoded: Vec<(String, Vec<u8>)> = jobs
        .par_iter()
        .map(|(name, w)| {
            let mut acc: Option<crate::codec::RgbImage> = None;
            for &((l, v), x) in w.iter() {
                let img = source.pair_image(l, v)?;
                let a = acc.get_or_insert_with(|| crate::codec::RgbImage {
                    width: 0,
                    height: 0,
                    data: vec![0.0; img.len()],
                });
                for (o, p) in a.data.iter_mut().zip(img.iter()) {
                    *o += (x as f32) * p;
                }
            }
            let mut img = acc.expect("a slice direction has ring neighbours");
            let (w, h) = source.image_size();
            (img.width, img.height) = (w, h);
            let (bytes, _) = crate::codec::encode_exr_half(&img).map_err(write_err)?;
            Ok((format!("{name}.exr"), bytes))
        })
        .collect::<Result<_>>()?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| write_err(e.to_string()))?;
    }
    let tmp = out.with_extension("partial");
    let file = std::fs::File::create(&tmp).map_err(|e| write_err(e.to_string()))?;
    let mut zip = zip::ZipWriter::new(std::io::BufWriter::new(file));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in &encoded {
        zip.start_file(name.as_str(), opts)
            .map_err(|e| write_err(e.to_string()))?;
        zip.write_all(bytes).map_err(|e| write_err(e.to_string()))?;
    }
    let mut inner = zip.finish().map_err(|e| write_err(e.to_string()))?;
    inner.flush().map_err(|e| write_err(e.to_string()))?;
    drop(inner);
    std::fs::rename(&tmp, out).map_err(|e| write_err(e.to_string()))?;
    Ok(encoded.len())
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
        fn image_size(&self) -> (usize, usize) {
            (self.full.width, self.full.height)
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
