//! Raw material for studying the error estimate's calibration: for the
//! materials and plans of `estimate_table`, one JSON line per (plan,
//! interpolation) with every held-out pair's error, range weight and
//! support spread, and every unmeasured pair's range weight, spread and
//! true squared error (same pixels).
//!
//!     cargo run --release --example estimate_study -- [--data ../shared/data] [--quick] > study.jsonl
//!
//! `--validation K` adds validation pairs to the plans (as the tables do);
//! the study's held-out data stays that of the cross-validation, which
//! folds them in like any other measured pair.

#[path = "common/estimate_materials.rs"]
mod estimate_materials;

use std::io::Write;

use anyhow::Result;
use btfio::slices::cut_slices;
use btfio::Rect;
use planner::estimate::{cross_validate, EstimateConfig};
use planner::{Interpolation, OutsideHull, ValueClamp};

fn main() -> Result<()> {
    let args = estimate_materials::table_args()?;
    let (data, quick) = (args.data.clone(), args.quick);
    let materials = estimate_materials::load(&data, &estimate_materials::SYNTH)?;
    let interps = [Interpolation::Linear, Interpolation::Natural, Interpolation::CUBIC];
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for (name, truth) in &materials {
        let n = truth.layout.len();
        let slices = cut_slices(truth)?;
        let all: Vec<(usize, usize)> = (0..n * n).map(|t| (t / n, t % n)).collect();
        let rect = Rect {
            x: 0,
            y: 0,
            width: truth.width,
            height: truth.height,
        };
        let full = truth.tile_samples(&all, rect);
        let fractions: &[f64] = if quick { &[0.12] } else { &[0.12, 0.2, 0.3] };
        for &frac in fractions {
            let count = (frac * (n * n) as f64).round() as usize;
            let plans = estimate_materials::table_plans(
                &slices,
                truth,
                count,
                (args.validation, args.validation_seed, args.validation_within),
            )?;
            for (label, plan) in plans {
                let pairs = plan.pair_tuples();
                let samples = truth.tile_samples(&pairs, rect);
                for &interp in &interps {
                    let cv = cross_validate(
                        &truth.layout,
                        &plan,
                        &samples.data,
                        rect.pixels(),
                        interp,
                        ValueClamp::Local,
                        EstimateConfig::default(),
                        None,
                    )?;
                    // The truth at the unmeasured pairs, on the same pixels.
                    let op = plan.compile_operator(&truth.layout, interp, OutsideHull::Nearest, ValueClamp::Local)?;
                    let ns = plan.pairs.len();
                    let mut input = Vec::with_capacity(cv.pixels.len() * ns * 3);
                    for &p in &cv.pixels {
                        input.extend_from_slice(&samples.data[p * ns * 3..(p + 1) * ns * 3]);
                    }
                    let mut pred = vec![0f32; cv.pixels.len() * n * n * 3];
                    op.apply_tile(&input, 3, &mut pred)?;
                    let true_se: Vec<f64> = cv
                        .unmeasured
                        .iter()
                        .map(|&t| {
                            let mut se = 0.0;
                            for (pi, &p) in cv.pixels.iter().enumerate() {
                                for c in 0..3 {
                                    let d = pred[(pi * n * n + t) * 3 + c] as f64
                                        - full.data[(p * n * n + t) * 3 + c] as f64;
                                    se += d * d;
                                }
                            }
                            se / (cv.pixels.len() * 3) as f64
                        })
                        .collect();
                    let line = serde_json::json!({
                        "material": name, "plan": label, "pairs": ns, "fraction": frac,
                        "interpolation": interp.to_string(), "n": n,
                        "held_target": cv.held_target, "held_error": cv.held_error,
                        "held_weight": cv.held_weight, "held_spread": cv.held_spread,
                        "unmeasured": cv.unmeasured, "unmeasured_weight": cv.unmeasured_weight,
                        "unmeasured_spread": cv.unmeasured_spread, "true_se": true_se,
                        "estimate": cv.calibrated_rmse(),
                    });
                    writeln!(out, "{line}")?;
                    eprintln!("{name} {label} {frac} {interp}: est {:.4}", cv.calibrated_rmse());
                }
            }
        }
    }
    Ok(())
}
