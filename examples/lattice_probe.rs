//! The two lattices an all-lattice one-shot plan can lay, against each
//! other (docs/results/2026-12-18-crossing-contrast.md): for each archive
//! and pair count, the one-shot plan with no priors and no greedy (its
//! lattice farthest-point first around the border) against the uniform
//! plan (the regular lattice), in dB of per-pixel RMSE over every pair
//! (positive: farthest-point better), beside what the same two plans score
//! interpolating the true mean luminance ABRDF and the slices' product
//! model (what `--lattice-choice` weighs).
//!
//!     cargo run --release --example lattice_probe -- ARCHIVE...
use anyhow::Result;
use btfeval::evaluate::plan_error;
use btfeval::reconstruct::ReconstructOptions;
use btfio::slices::cut_slices;
use btfio::{BtfArchive, FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::sampling::approx::approximate;
use planner::sampling::greedy::Reference;
use planner::{plan_from_slices, Interpolation, LowContrastModel, PlannerConfig, SamplingPlan};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opts = ReconstructOptions::default();
    for path in &args {
        let full = FullBtf::load(
            &BtfArchive::open(std::path::Path::new(path), None)?,
            DEFAULT_MEMORY_LIMIT,
        )?;
        let slices = cut_slices(&full)?;
        let n = full.layout.len();
        let lum = full.mean_luminance();
        let prod = approximate(&slices, &full.layout)?.hu.values;
        let mut line = format!("{}:", std::path::Path::new(path).file_name().unwrap().to_string_lossy());
        for count in [788usize, 1000, 1312, 1600, 1968] {
            let cfg = PlannerConfig {
                target_samples: Some(count),
                prior_share: 0.0,
                lattice_fraction: 1.0,
                trusted_lattice_fraction: 1.0,
                low_contrast_model: LowContrastModel::Lattice,
                lattice_choice: false,
                ..PlannerConfig::default()
            };
            let fp = plan_from_slices(&slices, &full.layout, &cfg)?.0;
            let uni = SamplingPlan::uniform(&full.layout, fp.pairs.len());
            let t = |p: &SamplingPlan| -> Result<f64> { Ok(plan_error(&full, p, &opts)?.rmse) };
            let r = |v: &[f64], p: &SamplingPlan| -> Result<f64> {
                Ok(Reference {
                    n,
                    ch: 1,
                    values: v,
                    weights: None,
                }
                .error(&p.pairs, Interpolation::CUBIC)?)
            };
            let db = |a: f64, b: f64| 20.0 * (b / a).log10();
            let true_db = db(t(&fp)?, t(&uni)?);
            let lum_db = db(r(&lum, &fp)?.sqrt(), r(&lum, &uni)?.sqrt());
            let prod_db = db(r(&prod, &fp)?.sqrt(), r(&prod, &uni)?.sqrt());
            line += &format!(" {count}: true {true_db:+.2} mean {lum_db:+.2} product {prod_db:+.2} |");
        }
        println!("{line}");
    }
    Ok(())
}
