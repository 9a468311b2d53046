//! How much a physical model of the highlight could give the greedy
//! (docs/results/2026-12-17-lobe-model.md): on the synthetic brushed metal,
//! greedy placement (the ceiling's seed and procedure) on an analytic
//! anisotropic GGX lobe with the material's true roughness, with an
//! isotropic lobe of the geometric-mean or the wide roughness, and with the
//! axes swapped, against the ceiling (greedy on the true mean ABRDF) and
//! the one-shot plan; gains in dB over a lattice of the same size.
//!
//!     cargo run --release --example lobe_model -- [ANISOTROPY 6] [ALPHA 0.05] [SEED 1]
use anyhow::Result;
use btfeval::evaluate::{ceiling_plan, plan_error};
use btfeval::reconstruct::ReconstructOptions;
use btfeval::{MaterialSpec, SynthPreset};
use btfio::slices::cut_slices;
use btfio::FullBtf;
use planner::sampling::greedy::{greedy_fill, Reference};
use planner::{plan_from_slices, PlannerConfig, SamplingPlan};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let aniso: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(6.0);
    let alpha: f64 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(0.05);
    let seed: u64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(1);
    // Diffuse level of the analytic model, against the lobe's 0.2 × D / 4 cos θv.
    let kd = 0.05;
    let spec = MaterialSpec {
        size: 24,
        seed,
        material: SynthPreset::Anisotropic,
        roughness: Some(alpha),
        anisotropy: Some(aniso),
        ..MaterialSpec::default()
    };
    let truth = FullBtf::from_synth(&spec.synthesise()?)?;
    let layout = truth.layout.clone();
    let n = layout.len();
    let slices = cut_slices(&truth)?;
    let opts = ReconstructOptions::default();
    let dirs: Vec<[f64; 3]> = layout.directions.iter().map(|d| d.unit_vector()).collect();
    let model = |ax: f64, ay: f64| -> Vec<f64> {
        (0..n * n)
            .map(|t| {
                let (a, b) = (dirs[t / n], dirs[t % n]);
                let h = [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
                let l = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
                let (hx, hy, hz) = (h[0] / l, h[1] / l, h[2] / l);
                let q = hx * hx / (ax * ax) + hy * hy / (ay * ay) + hz * hz;
                let d = 1.0 / (std::f64::consts::PI * ax * ay * q * q);
                let spec = d / (4.0 * b[2].max(0.05));
                kd * a[2] + 0.2 * spec
            })
            .collect()
    };
    for count in [788usize, 1312, 1968] {
        let rmse = |p: &SamplingPlan| plan_error(&truth, p, &opts).map(|e| e.rmse);
        let floor = rmse(&SamplingPlan::uniform(&layout, count))?;
        let db = |x: f64| 20.0 * (floor / x).log10();
        let ceil = db(rmse(&ceiling_plan(&truth, count, opts.interpolation)?)?);
        let cfg = PlannerConfig {
            target_samples: Some(count),
            ..PlannerConfig::default()
        };
        let hybrid = plan_from_slices(&slices, &layout, &cfg)?.0;
        let h = db(rmse(&hybrid)?);
        let mut line = format!("{count}: ceiling {ceil:+.2} hybrid {h:+.2} ({:.0} %)", 100.0 * h / ceil);
        for (name, ax, ay) in [
            ("true", alpha, alpha * aniso),
            ("iso-geo", alpha * aniso.sqrt(), alpha * aniso.sqrt()),
            ("iso-wide", alpha * aniso, alpha * aniso),
            ("swapped", alpha * aniso, alpha),
        ] {
            let values = model(ax, ay);
            let mut seedp = planner::plan::border_samples(n, n, 40);
            seedp.extend(planner::sampling::lattice(n, count / 4));
            seedp.sort_unstable();
            seedp.dedup();
            let reference = Reference {
                n,
                ch: 1,
                values: &values,
                weights: None,
            };
            let pairs = greedy_fill(&seedp, count, &reference, opts.interpolation)?;
            let mut plan = SamplingPlan::all_pairs(&layout);
            plan.pairs = pairs;
            plan.mandatory.retain(|m| plan.pairs.binary_search(m).is_ok());
            let g = db(rmse(&plan)?);
            line += &format!(" | {name}: {g:+.2} ({:.0} %)", 100.0 * g / ceil);
        }
        println!("{line}");
    }
    Ok(())
}
