//! A reconstruction against its reference: RMSE over every pair, pixel
//! and channel (and over the unmeasured pairs only), PSNR, largest error.

use anyhow::{bail, Result};
use btfio::{FullBtf, PairImages};
use rayon::prelude::*;

/// Error of a reconstruction against a reference, over every pair, pixel
/// and channel, in linear units.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct BtfDifference {
    /// RMSE over every pair, pixel and channel.
    pub rmse: f64,
    /// RMSE over the unmeasured pairs only.
    pub rmse_unmeasured: f64,
    /// RMSE / mean of the reference.
    pub relative_rmse: f64,
    /// 20 log10(peak / RMSE) with peak = the reference's 99.9th percentile.
    pub psnr_db: f64,
    /// Largest absolute error of any value.
    pub max_abs: f64,
}

/// Compares `test` against `reference` (same layout and image size); `measured`
/// lists the plan's (light, view) pairs, left out of `rmse_unmeasured`.
pub fn compare(reference: &FullBtf, test: &FullBtf, measured: &[(usize, usize)]) -> Result<BtfDifference> {
    let is_measured = comparable(reference, test, measured)?;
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
    let mut sample: Vec<f32> = reference.data.iter().step_by(7).copied().collect();
    let k = ((sample.len() as f64) * 0.999) as usize;
    let peak = if sample.is_empty() {
        0.0
    } else {
        let k = k.min(sample.len() - 1);
        *sample.select_nth_unstable_by(k, f32::total_cmp).1 as f64
    };
    Ok(figures(&per_pair, &is_measured, len, peak))
}

/// [`compare`] of two BTFs read image by image (archives on disk, a
/// [`btfio::SpilledBtf`]): the same figures, bit for bit, without holding
/// either BTF. The reference is read twice (the PSNR's percentile is an
/// exact two-pass selection, [`planner::quantile`]), the test once.
pub fn compare_streamed(
    reference: &impl PairImages,
    test: &impl PairImages,
    measured: &[(usize, usize)],
) -> Result<BtfDifference> {
    let is_measured = comparable(reference, test, measured)?;
    reference.require_all_pairs()?;
    test.require_all_pairs()?;
    let n = reference.layout().len();
    let (rw, rh) = reference.image_size();
    let len = rw * rh * 3;
    // compare's peak sample: every 7th value in the pair-major order.
    let sampled = |p: usize, img: &[f32], h: &mut planner::quantile::KeyHistogram| {
        let first = (7 - (p * len) % 7) % 7;
        h.add(img.iter().skip(first).step_by(7).copied());
    };
    let fresh = planner::quantile::KeyHistogram::new(None);
    // One histogram per thread (512 KB each), the per-pair sums in a list.
    type Part = (Vec<(usize, (f64, f64, f64))>, planner::quantile::KeyHistogram);
    let (mut per_pair, first): Part = (0..n * n)
        .into_par_iter()
        .try_fold(
            || (Vec::new(), fresh.clone()),
            |(mut sums, mut h): Part, p| -> Result<Part> {
                let a = reference.pair_image(p / n, p % n)?;
                let b = test.pair_image(p / n, p % n)?;
                let (mut se, mut sum, mut mx) = (0.0, 0.0, 0.0f64);
                for (x, y) in a.iter().zip(b.iter()) {
                    let d = (*x - *y) as f64;
                    se += d * d;
                    sum += *x as f64;
                    mx = mx.max(d.abs());
                }
                sampled(p, &a, &mut h);
                sums.push((p, (se, sum, mx)));
                Ok((sums, h))
            },
        )
        .try_reduce(
            || (Vec::new(), fresh.clone()),
            |(mut a, ha), (b, hb)| {
                a.extend(b);
                Ok((a, ha.merge(&hb)))
            },
        )?;
    // Summed in pair order, as compare sums them.
    per_pair.sort_unstable_by_key(|t| t.0);
    let per_pair: Vec<(f64, f64, f64)> = per_pair.into_iter().map(|(_, t)| t).collect();
    let mut first = Some(first);
    let peak = planner::quantile::select(
        false,
        |count| ((count as f64 * 0.999) as u64).min(count - 1),
        |h| -> Result<_> {
            if let Some(f) = first.take() {
                return Ok(f);
            }
            (0..n * n)
                .into_par_iter()
                .map(|p| {
                    let mut part = h.clone();
                    sampled(p, &reference.pair_image(p / n, p % n)?, &mut part);
                    Ok(part)
                })
                .try_reduce(|| h.clone(), |a, b| Ok(a.merge(&b)))
        },
    )?
    .map_or(0.0, |v| v as f64);
    Ok(figures(&per_pair, &is_measured, len, peak))
}

/// Checks that two BTFs have one layout and image size; returns which
/// pairs (HU order) `measured` names.
fn comparable(reference: &impl PairImages, test: &impl PairImages, measured: &[(usize, usize)]) -> Result<Vec<bool>> {
    let (rl, tl) = (reference.layout(), test.layout());
    if rl.directions != tl.directions {
        bail!(
            "the two BTFs have different layouts ({:?}, {} directions vs {:?}, {} directions)",
            rl.name,
            rl.len(),
            tl.name,
            tl.len()
        );
    }
    let ((rw, rh), (tw, th)) = (reference.image_size(), test.image_size());
    if (rw, rh) != (tw, th) {
        bail!("the two BTFs differ in image size: {rw}×{rh} vs {tw}×{th} px");
    }
    let n = rl.len();
    let mut is_measured = vec![false; n * n];
    for &(l, v) in measured {
        is_measured[l * n + v] = true;
    }
    Ok(is_measured)
}

/// The figures from each pair's (squared error, reference sum, largest
/// error), summed in pair order, and the PSNR's peak; `len` values per pair.
fn figures(per_pair: &[(f64, f64, f64)], is_measured: &[bool], len: usize, peak: f64) -> BtfDifference {
    let total = (per_pair.len() * len) as f64;
    let se: f64 = per_pair.iter().map(|t| t.0).sum();
    let unmeasured: Vec<f64> = per_pair
        .iter()
        .zip(is_measured)
        .filter(|(_, m)| !**m)
        .map(|(t, _)| t.0)
        .collect();
    let mean = per_pair.iter().map(|t| t.1).sum::<f64>() / total;
    let rmse = (se / total).sqrt();
    BtfDifference {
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streamed comparison gives compare's figures bit for bit.
    #[test]
    fn streamed_equals_in_memory() {
        let layout = planner::Layout::from_ring_spec("rings", &[(0.0, 1), (30.0, 6), (60.0, 8)]).unwrap();
        let mut a = FullBtf::zeros(layout, 5, 3, u64::MAX).unwrap();
        let mut b = FullBtf::zeros(a.layout.clone(), 5, 3, u64::MAX).unwrap();
        for (i, (x, y)) in a.data.iter_mut().zip(b.data.iter_mut()).enumerate() {
            *x = ((i * 7919) % 997) as f32 * 0.01;
            *y = *x + ((i * 31) % 13) as f32 * 0.001 - 0.005;
        }
        let measured = [(0, 0), (3, 4), (14, 2)];
        let m = compare(&a, &b, &measured).unwrap();
        let s = compare_streamed(&a, &b, &measured).unwrap();
        assert_eq!(serde_json::to_string(&m).unwrap(), serde_json::to_string(&s).unwrap());
    }
}
