//! The planner-accuracy table of docs/results/2026-12-15-planner-priors.md:
//! on every material at hand (the shared sets and built-in synthetic
//! materials of several kinds, seeds and roughnesses), at the one-shot
//! planner's own count and at 20 % and 30 % of the pairs, the per-pixel
//! RMSE over every pair of a lattice of the same size (floor), a greedy
//! plan that knows the true mean ABRDF (ceiling), the one-shot `hybrid`
//! plan and the `adaptive` plan (rounds measured from the archive), all
//! with cubic-local (or `--interpolation`; `--auto` for the default
//! reconstruction, below); gains in dB over the lattice and as a
//! share of the ceiling's gain; planning times.
//!
//!     cargo run --release --example planner_table -- [--data ../shared/data] [--quick]
//!         [--prior-share 0.6] [--lattice-fraction 0.5] [--trusted-lattice-fraction 0.35] [--lattice-choice true]
//!         [--interpolation cubic] [--only NAME]
//!         [--counts 600,700,788] [--archive PATH]... [--greedy-model auto|lobe|slices]
//!         [--adaptive-model basis|committee] [--low-contrast-model basis|lattice] [--auto]
//!
//! `--quick`: the planner's own count only; `--only NAME`: the materials
//! whose name contains NAME; `--counts`: these pair counts instead of the
//! planner's own, 20 % and 30 % (a budget sweep, to see how the plan's
//! quality moves with the count); `--archive`: these archives instead of
//! the built-in list (e.g. a material rendered with ../shared/tools). Prints a Markdown table and,
//! last, a summary line with the worst cells. Shares of a ceiling under
//! 1 dB are left out (—): there only the loss to the lattice counts.
//! `--auto`: every plan (lattice, hybrid, adaptive) is reconstructed with
//! `--interpolation auto`'s choice (the default reconstruction since
//! 2026-12-18: chosen from the plan's own samples on the 64² crop, basis
//! reconstructions weighed on material plans), and the ceiling is the best
//! of the greedy oracle plans placed for cubic-local, linear and natural,
//! each scored with its own interpolation.
//! `SLICE_STATS=1` also prints each material's slice contrasts on stderr;
//! `MODEL_STATS=1` each material's slice models against the truth and what
//! the one-shot plan chose (`model_contrast`, `greedy_on`, `slice_basis`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use btfeval::evaluate::{auto_plan_error, best_ceiling_rmse, ceiling_plan, plan_error};
use btfeval::reconstruct::ReconstructOptions;
use btfeval::simulate::adaptive_from_truth;
use btfeval::{MaterialSpec, SynthPreset};
use btfio::slices::cut_slices;
use btfio::BtfArchive;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::{plan_from_slices, Interpolation, PlannerConfig, SamplingPlan};

struct Material {
    name: String,
    truth: FullBtf,
}

fn materials(data: &Path, only: Option<&str>, extra: &[PathBuf]) -> Result<Vec<Material>> {
    let wanted = |name: &str| only.is_none_or(|o| name.contains(o));
    let mut out = Vec::new();
    for path in extra {
        let archive = BtfArchive::open(path, None).with_context(|| format!("opening {}", path.display()))?;
        out.push(Material {
            name: path
                .file_name()
                .map_or_else(|| path.display().to_string(), |f| f.to_string_lossy().into_owned()),
            truth: FullBtf::load(&archive, DEFAULT_MEMORY_LIMIT)?,
        });
    }
    if !extra.is_empty() {
        out.retain(|m| wanted(&m.name));
        return Ok(out); // the given archives alone
    }
    for f in [
        "glazed-tile-32.ubo2003.zip",
        "glazed-tile-32.exr.zip",
        "leather-dark-32.ubo2003.zip",
        "weave-gold-32.ubo2003.zip",
        "weave-gold-16.exr.zip",
    ] {
        if !wanted(f) {
            continue;
        }
        let path = data.join(f);
        let archive = BtfArchive::open(&path, None).with_context(|| format!("opening {}", path.display()))?;
        out.push(Material {
            name: f.to_string(),
            truth: FullBtf::load(&archive, DEFAULT_MEMORY_LIMIT)?,
        });
    }
    let synth = |preset, seed, roughness: Option<f64>| MaterialSpec {
        size: 24,
        seed,
        material: preset,
        roughness,
        ..MaterialSpec::default()
    };
    for (label, args) in [
        ("synth default s1", synth(SynthPreset::Default, 1, None)),
        ("synth default s7", synth(SynthPreset::Default, 7, None)),
        ("synth default s3 α0.04", synth(SynthPreset::Default, 3, Some(0.04))),
        ("synth default s5 α0.30", synth(SynthPreset::Default, 5, Some(0.30))),
        ("synth sharp s1", synth(SynthPreset::Sharp, 1, None)),
        ("synth sharp s4 α0.06", synth(SynthPreset::Sharp, 4, Some(0.06))),
        ("synth broad s2", synth(SynthPreset::Broad, 2, None)),
        ("synth anisotropic s1", synth(SynthPreset::Anisotropic, 1, None)),
        (
            "synth anisotropic s2 ×3",
            MaterialSpec {
                anisotropy: Some(3.0),
                ..synth(SynthPreset::Anisotropic, 2, None)
            },
        ),
        (
            "synth anisotropic s3 ×12 α0.03",
            MaterialSpec {
                anisotropy: Some(12.0),
                ..synth(SynthPreset::Anisotropic, 3, Some(0.03))
            },
        ),
        ("synth diffuse s1", synth(SynthPreset::Diffuse, 1, None)),
        ("synth diffuse s6", synth(SynthPreset::Diffuse, 6, None)),
    ] {
        if !wanted(label) {
            continue;
        }
        let s = args.synthesise()?;
        out.push(Material {
            name: label.to_string(),
            truth: FullBtf::from_synth(&s)?,
        });
    }
    Ok(out)
}

/// `MODEL_STATS=1`: how well the slices' models predict the true mean
/// luminance ABRDF (relative RMSE at the best scale), and how much of each a
/// lattice of 788 pairs misses (relative RMSE of its cubic interpolation):
/// the product model, the built-in basis fitted to the slices, the truth.
fn model_stats(m: &Material, slices: &planner::SliceSet) -> Result<()> {
    let layout = &m.truth.layout;
    let n = layout.len();
    let lum: Vec<f64> = m
        .truth
        .mean_abrdf()
        .chunks(3)
        .map(|c| (c[0] + c[1] + c[2]) / 3.0)
        .collect();
    let product = planner::sampling::approx::approximate(slices, layout)?.hu.values;
    let basis = btfio::basis::builtin(layout)?;
    let fit = planner::sampling::slice_basis::fit_slices(&basis, layout, slices)?;
    let vs_truth = |x: &[f64]| {
        let a = x.iter().zip(&lum).map(|(p, q)| p * q).sum::<f64>() / x.iter().map(|p| p * p).sum::<f64>().max(1e-300);
        let e: f64 = x.iter().zip(&lum).map(|(p, q)| (a * p - q).powi(2)).sum();
        (e / lum.iter().map(|q| q * q).sum::<f64>()).sqrt()
    };
    let lattice = planner::sampling::lattice(n, 788);
    let lattice_miss = |x: &[f64]| -> Result<f64> {
        let r = planner::sampling::greedy::Reference {
            n,
            ch: 1,
            values: x,
            weights: None,
        };
        Ok((r.error(&lattice, Interpolation::CUBIC)? / x.iter().map(|v| v * v).sum::<f64>()).sqrt())
    };
    eprintln!(
        "{}: error against the truth: product {:.3}, slice basis {:.3} ({}); a 788-pair lattice misses: truth {:.3}, product {:.3}, slice basis {:.3}",
        m.name,
        vs_truth(&product),
        vs_truth(&fit.prediction),
        fit.summary(),
        lattice_miss(&lum)?,
        lattice_miss(&product)?,
        lattice_miss(&fit.prediction)?
    );
    Ok(())
}

/// The one-shot plan of every material at its own count, reconstructed
/// with each interpolation and clamp: per-pixel RMSE over all pairs.
fn compare_interpolations(data: &Path, only: Option<&str>, cfg: &PlannerConfig) -> Result<()> {
    use planner::ValueClamp;
    let variants = [
        (Interpolation::CUBIC, ValueClamp::SampleRange),
        (Interpolation::CUBIC, ValueClamp::Local),
        (Interpolation::Linear, ValueClamp::SampleRange),
        (Interpolation::Natural, ValueClamp::SampleRange),
        (Interpolation::Natural, ValueClamp::Local),
    ];
    let names: Vec<String> = variants.iter().map(|(i, c)| format!("{i} / {c}")).collect();
    println!("| material | pairs | {} |", names.join(" | "));
    println!("|---|---|{}", "---|".repeat(variants.len()));
    for m in materials(data, only, &[])? {
        let slices = cut_slices(&m.truth)?;
        let cfg = btfio::measured::planner_config(cfg, &m.truth.layout, &slices)?;
        let (plan, _) = plan_from_slices(&slices, &m.truth.layout, &cfg)?;
        let mut cells = Vec::new();
        for (interpolation, clamp) in variants {
            let opts = ReconstructOptions {
                interpolation,
                clamp,
                ..ReconstructOptions::default()
            };
            cells.push(format!("{:.5}", plan_error(&m.truth, &plan, &opts)?.rmse));
        }
        println!("| {} | {} | {} |", m.name, plan.pairs.len(), cells.join(" | "));
    }
    Ok(())
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let mut data = PathBuf::from("../shared/data");
    let mut quick = false;
    let mut cfg = PlannerConfig::default();
    let mut clamp: Option<planner::ValueClamp> = None;
    let mut compare = false;
    let mut only: Option<String> = None;
    let mut counts_given: Option<Vec<usize>> = None;
    let mut extra: Vec<PathBuf> = Vec::new();
    let mut auto = false;
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--data" => data = PathBuf::from(value()?),
            "--quick" => quick = true,
            "--prior-share" => cfg.prior_share = value()?.parse()?,
            "--lattice-fraction" => cfg.lattice_fraction = value()?.parse()?,
            "--trusted-lattice-fraction" => cfg.trusted_lattice_fraction = value()?.parse()?,
            "--lattice-choice" => cfg.lattice_choice = value()?.parse()?,
            "--interpolation" => cfg.interpolation = value()?.parse()?,
            "--clamp" => clamp = Some(value()?.parse()?),
            "--compare-interpolations" => compare = true,
            "--only" => only = Some(value()?),
            "--greedy-model" => cfg.greedy_model = value()?.parse()?,
            "--adaptive-model" => cfg.adaptive_model = value()?.parse()?,
            "--low-contrast-model" => cfg.low_contrast_model = value()?.parse()?,
            "--adaptive-rounds" => cfg.adaptive_rounds = value()?.parse()?,
            "--archive" => extra.push(PathBuf::from(value()?)),
            "--auto" => auto = true,
            "--counts" => {
                counts_given = Some(
                    value()?
                        .split(',')
                        .map(|c| c.trim().parse::<usize>().with_context(|| format!("--counts: {c:?}")))
                        .collect::<Result<_>>()?,
                )
            }
            o => anyhow::bail!("unknown argument {o:?}"),
        }
    }
    let interp: Interpolation = cfg.interpolation;
    let mut opts = ReconstructOptions {
        interpolation: interp,
        ..ReconstructOptions::default()
    };
    if let Some(c) = clamp {
        opts.clamp = c;
    }
    if compare {
        return compare_interpolations(&data, only.as_deref(), &cfg);
    }
    println!(
        "interpolation {}, prior share {}, lattice fraction {}\n",
        if auto { "auto".to_string() } else { interp.to_string() },
        cfg.prior_share,
        cfg.lattice_fraction
    );
    println!("| material | pairs | lattice RMSE | ceiling dB | hybrid dB (share) | adaptive dB (share) | plan s (hybrid / adaptive) |");
    println!("|---|---|---|---|---|---|---|");
    let (mut worst_hybrid, mut worst_adaptive, mut worst_loss) = (
        (f64::MAX, String::new()),
        (f64::MAX, String::new()),
        (f64::MAX, String::new()),
    );
    for m in materials(&data, only.as_deref(), &extra)? {
        let n = m.truth.layout.len();
        let slices = cut_slices(&m.truth)?;
        let cfg = btfio::measured::planner_config(&cfg, &m.truth.layout, &slices)?;
        if std::env::var_os("SLICE_STATS").is_some() {
            let stat = |p: &[f64; 24]| {
                let (lo, hi) = p.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
                (lo / hi, hi)
            };
            let e: Vec<String> = (0..4)
                .map(|e| {
                    let (ar, ah) = stat(&slices.axial[e]);
                    let (dr, dh) = stat(&slices.diagonal[e]);
                    format!("e{e}: axial min/max {ar:.2} (max {ah:.3}), diag min/max {dr:.3} (max {dh:.3})")
                })
                .collect();
            eprintln!("{}: {}", m.name, e.join("; "));
        }
        if std::env::var_os("MODEL_STATS").is_some() {
            model_stats(&m, &slices)?;
        }
        let t = Instant::now();
        let (own, _) = plan_from_slices(&slices, &m.truth.layout, &cfg)?;
        let own_s = t.elapsed().as_secs_f64();
        if std::env::var_os("MODEL_STATS").is_some() {
            eprintln!(
                "  model_contrast {:.3}, greedy_on {}, slice_basis {}",
                own.parameters["model_contrast"].as_f64().unwrap_or(f64::NAN),
                own.parameters["greedy_on"],
                own.parameters["slice_basis"]
            );
        }
        if std::env::var_os("LOBE_STATS").is_some() {
            eprintln!("{}: lobe fit {}", m.name, own.parameters["lobe_fit"]);
        }
        let mut counts = vec![(own.pairs.len(), Some((own, own_s)))];
        if let Some(given) = &counts_given {
            counts = given.iter().map(|&c| (c, None)).collect();
        } else if !quick {
            counts.push(((0.2 * (n * n) as f64).round() as usize, None));
            counts.push(((0.3 * (n * n) as f64).round() as usize, None));
        }
        for (count, given) in counts {
            let c = PlannerConfig {
                target_samples: given.is_none().then_some(count),
                ..cfg.clone()
            };
            let (hybrid, hybrid_s) = match given {
                Some(g) => g,
                None => {
                    let t = Instant::now();
                    let p = plan_from_slices(&slices, &m.truth.layout, &c)?.0;
                    (p, t.elapsed().as_secs_f64())
                }
            };
            let t = Instant::now();
            let adaptive = adaptive_from_truth(&slices, &m.truth, &c)?.plan;
            let adaptive_s = t.elapsed().as_secs_f64();
            let rmse = |p: &SamplingPlan| -> Result<f64> {
                Ok(match auto {
                    true => auto_plan_error(&m.truth, p, &opts)?.0,
                    false => plan_error(&m.truth, p, &opts)?.rmse,
                })
            };
            let floor = rmse(&SamplingPlan::uniform(&m.truth.layout, count))?;
            let ceiling = if auto {
                best_ceiling_rmse(&m.truth, count, &opts)?
            } else {
                rmse(&ceiling_plan(&m.truth, count, interp)?)?
            };
            let db = |x: f64| 20.0 * (floor / x).log10();
            let (h, a) = (db(rmse(&hybrid)?), db(rmse(&adaptive)?));
            // A share of a ceiling under 1 dB says nothing (the greedy ceiling can
            // even lose to the lattice on matte materials): such cells are judged
            // by the loss to the lattice alone.
            let meaningful = db(ceiling) >= 1.0;
            let share = |x: f64| 100.0 * x / db(ceiling);
            let shown = |x: f64| {
                if meaningful {
                    format!("{:.0} %", share(x))
                } else {
                    "—".into()
                }
            };
            let cell = format!("{} @ {count}", m.name);
            if meaningful && share(h) < worst_hybrid.0 {
                worst_hybrid = (share(h), cell.clone());
            }
            if meaningful && share(a) < worst_adaptive.0 {
                worst_adaptive = (share(a), cell.clone());
            }
            if h < worst_loss.0 {
                worst_loss = (h, cell.clone());
            }
            println!(
                "| {} | {count} | {floor:.5} | {:+.2} | {h:+.2} ({}) | {a:+.2} ({}) | {hybrid_s:.2} / {adaptive_s:.2} |",
                m.name,
                db(ceiling),
                shown(h),
                shown(a)
            );
        }
    }
    // No cell with a ceiling of 1 dB or more (e.g. --only a diffuse material): say so.
    let worst = |w: &(f64, String)| {
        if w.1.is_empty() {
            "none".to_string()
        } else {
            format!("{:.0} % ({})", w.0, w.1)
        }
    };
    let loss = if worst_loss.1.is_empty() {
        "none (no material)".to_string() // e.g. --only matching nothing
    } else {
        format!("{:+.2} dB ({})", worst_loss.0, worst_loss.1)
    };
    println!(
        "\nwhere the ceiling gains ≥ 1 dB: worst hybrid share {}, worst adaptive share {}; everywhere: worst hybrid gain {loss}",
        worst(&worst_hybrid),
        worst(&worst_adaptive),
    );
    Ok(())
}
