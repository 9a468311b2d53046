//! A reconstruction against its reference: RMSE over every pair, pixel
//! and channel (and over the unmeasured pairs only), PSNR, largest error.

use anyhow::{bail, Result};
use btfio::FullBtf;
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
    Ok(BtfDifference {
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
