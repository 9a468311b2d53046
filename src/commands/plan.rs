//! `btf plan`: slices → sampling plan, with timings per step and (for a
//! full input archive) the plan's quality between a lattice floor and a
//! greedy ceiling.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use btfio::BtfArchive;
use planner::{plan_for_scene, AdaptivePlan, Interpolation, Layout, Method, PlannerConfig, SamplingPlan};

use crate::cli::{ListFormat, PlanArgs, Strategy};
use btfeval::evaluate::plan_quality;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};

pub fn config(args: &PlanArgs) -> Result<PlannerConfig> {
    anyhow::ensure!(
        args.tau1.is_finite() && args.tau1 >= 0.0,
        "--tau1 must be a non-negative number of degrees"
    );
    anyhow::ensure!(args.tau2.is_finite() && args.tau2 >= 0.0, "--tau2 must be non-negative");
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.lattice_fraction),
        "--lattice-fraction must lie in [0, 1]"
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.trusted_lattice_fraction),
        "--trusted-lattice-fraction must lie in [0, 1]"
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.prior_share),
        "--prior-share must lie in [0, 1]"
    );
    Ok(PlannerConfig {
        method: match args.strategy {
            Strategy::Paper => Method::Paper,
            Strategy::Adaptive => Method::Adaptive,
            _ => Method::Hybrid,
        },
        tau1_deg: args.tau1,
        tau2: args.tau2,
        refine_m: args.refine_m,
        target_samples: args.target_samples,
        interpolation: args.interpolation.parse()?,
        lattice_fraction: args.lattice_fraction,
        trusted_lattice_fraction: args.trusted_lattice_fraction,
        lattice_choice: args.lattice_choice,
        prior_share: args.prior_share,
        greedy_model: args.greedy_model.parse()?,
        low_contrast_model: args.low_contrast_model.parse()?,
        border: 40,
        max_block_density: args.max_block_density,
        scene_lattice_fraction: args.scene_lattice_fraction,
        adaptive_rounds: args
            .adaptive_rounds
            .unwrap_or(if args.target_rmse.is_some() || args.target_psnr.is_some() {
                TARGET_ADAPTIVE_ROUNDS
            } else {
                planner::sampling::DEFAULT_ADAPTIVE_ROUNDS
            }),
        adaptive_model: args.adaptive_model.parse()?,
        ..PlannerConfig::default()
    })
}

/// Adaptive rounds after round 1 with a quality target: smaller rounds stop
/// measuring closer to it (the target table, docs/results/2026-12-16-target-rmse.md,
/// was measured with 10).
const TARGET_ADAPTIVE_ROUNDS: usize = 10;

/// `--target-rmse` / `--target-psnr`: the adaptive planner's stopping rule
/// (a one-shot plan sees only the slices' mean luminance, which cannot
/// predict a per-pixel error: the texture is not in it).
fn quality_target(args: &PlanArgs, _layout: &Layout) -> Result<Option<btfio::measured::QualityTarget>> {
    let rmse = match (args.target_rmse, args.target_psnr) {
        (Some(r), _) => r,
        (None, Some(p)) => {
            anyhow::ensure!(p.is_finite(), "--target-psnr must be a number of dB");
            10f64.powf(-p / 20.0)
        }
        (None, None) => return Ok(None),
    };
    anyhow::ensure!(
        rmse.is_finite() && rmse > 0.0,
        "--target-rmse must be a positive RMSE in linear units"
    );
    if args.strategy != Strategy::Adaptive {
        bail!(
            "--target-rmse/--target-psnr need --strategy adaptive: the target is checked against the error estimated \
             from measured images after each round, and a one-shot plan ({:?}) has only the slices' mean luminance, \
             which holds no per-pixel texture to predict it from",
            args.strategy
        );
    }
    let interpolation: planner::Interpolation = args.interpolation.parse()?;
    if interpolation.needs_basis() {
        bail!("--target-rmse is estimated for an interpolation; {interpolation} needs a basis fit per round: use cubic, linear or natural");
    }
    Ok(Some(btfio::measured::QualityTarget {
        rmse,
        interpolation,
        clamp: planner::ValueClamp::Local,
    }))
}

pub fn run(args: PlanArgs, verbose: bool) -> Result<()> {
    let t_load = Instant::now();
    let archive = match &args.input {
        Some(p) => Some(BtfArchive::open(p, None)?),
        None => None,
    };
    // Planning reads only the images it needs (the slices' pairs, the
    // adaptive rounds' pairs); the whole BTF is decoded only for -v, to
    // score the plan against the lattice floor and the greedy ceiling.
    let full = match (&archive, verbose) {
        (Some(a), true) => Some(FullBtf::load(a, DEFAULT_MEMORY_LIMIT)?),
        _ => None,
    };
    let layout = match &archive {
        Some(a) => a.layout().clone(),
        None => Layout::by_name(&args.layout)?,
    };
    let load_s = t_load.elapsed().as_secs_f64();
    let t_plan = Instant::now();
    let scene = btfeval::scene::resolve(&args.scene, &layout)?;
    if scene.is_some() && !matches!(args.strategy, Strategy::Hybrid) {
        bail!(
            "--scene {} needs --strategy hybrid (the {:?} strategy does not plan for a scene)",
            args.scene,
            args.strategy
        );
    }
    if args.measured.is_some() && args.strategy != Strategy::Adaptive {
        bail!("--measured is for --strategy adaptive (the images measured in earlier rounds)");
    }
    let target = quality_target(&args, &layout)?;
    let mut round_estimates: Vec<btfio::measured::RoundEstimate> = Vec::new();
    let mut pending: Option<AdaptivePlan> = None;
    let (plan, report) = match args.strategy {
        Strategy::Adaptive => {
            let mut cfg = config(&args)?;
            if target.is_some() && cfg.target_samples.is_none() {
                // The budget becomes the cap: the planner's largest share.
                cfg.target_samples = Some((cfg.max_fraction * (layout.len() * layout.len()) as f64) as usize);
            }
            cfg.seed_at_own_budget = target.is_some();
            if let Some(path) = &args.basis {
                if cfg.adaptive_model != planner::AdaptiveModel::Basis {
                    bail!("--basis goes with --adaptive-model basis: the committee rounds use no basis");
                }
                cfg.adaptive_basis = Some(planner::SharedBasis(btfeval::basis::load(Some(path), &layout)?));
            }
            // Each round measured from `source` (None: nothing yet), to the target if one is set.
            let mut adaptive = |slices: &planner::SliceSet, source: Option<&BtfArchive>| -> Result<AdaptivePlan> {
                Ok(match target {
                    Some(t) => {
                        let (a, est) = btfio::measured::plan_adaptive_to_target(slices, &layout, &cfg, source, t)?;
                        round_estimates = est;
                        a
                    }
                    None => btfio::measured::plan_adaptive_measured(slices, &layout, &cfg, source)?,
                })
            };
            let a = match (&archive, &args.slices) {
                (Some(f), _) => {
                    if args.measured.is_some() {
                        bail!(
                            "--measured goes with --slices; with --input every round is measured from the full archive"
                        );
                    }
                    // As `adaptive_from_truth`, reading each round's images from the archive.
                    adaptive(&btfio::slices::cut_slices(f)?, Some(f))?
                }
                (None, Some(s)) => {
                    let measured = match &args.measured {
                        Some(m) => Some(BtfArchive::open(m, Some(layout.clone()))?),
                        None => None,
                    };
                    adaptive(&btfio::slices::read_slice_archive(s)?, measured.as_ref())
                        .context("reading the measured images")?
                }
                (None, None) => bail!(
                    "the adaptive planner needs slices: give --input <full archive> or --slices <slice archive> \
                     [--measured <images measured so far>]"
                ),
            };
            let (mut plan, report) = (a.plan.clone(), a.report.clone());
            if let Some(t) = target {
                // What a rig's later run needs to continue the same rounds.
                plan.parameters["target_rmse"] = t.rmse.into();
                plan.parameters["target_samples_cap"] = serde_json::json!(cfg.target_samples);
            }
            pending = Some(a);
            (plan, Some(report))
        }
        Strategy::Uniform => (
            SamplingPlan::uniform(&layout, args.target_samples.unwrap_or(1500)),
            None,
        ),
        Strategy::All => (SamplingPlan::all_pairs(&layout), None),
        Strategy::Basis => {
            let basis = btfeval::basis::load(args.basis.as_deref(), &layout)?;
            let count = args.target_samples.unwrap_or(planner::basis::design::DEFAULT_SAMPLES);
            // With slices, their highlights are measured first.
            let slices = match (&archive, &args.slices) {
                (Some(f), _) => Some(btfio::slices::cut_slices(f)?),
                (None, Some(s)) => Some(btfio::slices::read_slice_archive(s)?),
                (None, None) => None,
            };
            let plan = match &slices {
                Some(sl) => planner::basis::design::plan_for_basis_from_slices(
                    &layout,
                    &basis,
                    args.basis_pivots,
                    count,
                    sl,
                    args.basis_prior_share,
                )?,
                None => planner::basis::design::plan_for_basis(&layout, &basis, args.basis_pivots, count)?,
            };
            (plan, None)
        }
        Strategy::Hybrid | Strategy::Paper => {
            let slices = match (&archive, &args.slices) {
                (Some(f), _) => btfio::slices::cut_slices(f)?,
                (None, Some(s)) => btfio::slices::read_slice_archive(s)?,
                (None, None) => bail!(
                    "the {:?} planner needs slices: give --input <full archive> or --slices <slice archive>",
                    args.strategy
                ),
            };
            let mut cfg = config(&args)?;
            if let (Some(path), Strategy::Hybrid) = (&args.basis, args.strategy) {
                // The basis the one-shot plan fits to low-contrast slices.
                cfg.adaptive_basis = Some(planner::SharedBasis(btfeval::basis::load(Some(path), &layout)?));
            }
            if scene.is_none() {
                cfg = btfio::measured::planner_config(&cfg, &layout, &slices)?;
            }
            let (plan, report) = plan_for_scene(&slices, &layout, &cfg, scene.as_ref())?;
            (plan, Some(report))
        }
    };
    let plan = if args.validation_pairs > 0 {
        if pending.as_ref().is_some_and(|a| !a.complete()) {
            bail!(
                "--validation-pairs with --strategy adaptive: rounds are still to be measured, and each run would \
                 draw new validation pairs; measure the rounds first, then run once more with --validation-pairs K \
                 (the plan is then final and the pairs are drawn once)"
            );
        }
        plan.with_validation(&layout, args.validation_pairs, args.validation_seed)
            .with_context(|| format!("drawing {} validation pairs", args.validation_pairs))?
    } else {
        plan
    };
    let plan_s = t_plan.elapsed().as_secs_f64();
    let text = match args.format {
        ListFormat::Json => btfeval::plan_files::plan_json_with_directions(&plan, &layout)?,
        ListFormat::Csv => btfeval::plan_files::plan_csv(&plan, &layout, &args.image_ext)?,
    };
    std::fs::write(&args.output, text).with_context(|| format!("writing {}", args.output.display()))?;
    let n = layout.len() * layout.len();
    println!(
        "plan ({:?}): {} of {} pairs ({:.1} %), {} mandatory, {} for validation, specular pre-interpolation {}, in {:.3} s; written to {}",
        args.strategy,
        plan.pairs.len(),
        n,
        100.0 * plan.pairs.len() as f64 / n as f64,
        plan.mandatory.len(),
        plan.validation.len(),
        if plan.specular_preinterpolation {
            format!("on (rings {:?})", plan.specular_rings)
        } else {
            "off".into()
        },
        plan_s,
        args.output.display()
    );
    if let Some(t) = target {
        let last = round_estimates.last();
        let reached = plan.parameters["stopped_early"].as_bool().unwrap_or(false);
        println!(
            "  target RMSE {:.5} ({:.2} dB): {} (estimated per round, pairs → RMSE: {})",
            t.rmse,
            -20.0 * t.rmse.log10(),
            match (reached, last) {
                (true, Some((n, e))) => format!(
                    "reached with {n} pairs, estimated {e:.5} (≤ {:.2} × the target, the estimate's safety margin)",
                    btfio::measured::TARGET_MARGIN
                ),
                (false, Some((n, e))) if pending.as_ref().is_some_and(|a| a.complete()) => format!(
                    "not reached within the cap of {} pairs (estimated {e:.5} at {n}); raise --target-samples",
                    plan.pairs.len()
                ),
                (false, None) if pending.as_ref().is_some_and(|a| a.complete()) => {
                    "the cap was spent before any round could be estimated".to_string()
                }
                (false, _) => "not reached yet: measure the next round".to_string(),
                (true, None) => "reached".to_string(),
            },
            round_estimates
                .iter()
                .map(|(n, e)| format!("{n} → {e:.5}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some(a) = &pending {
        println!(
            "  adaptive: {} rounds so far ({}), trust in the slice model {}",
            a.rounds.len(),
            a.rounds
                .iter()
                .map(|r| r.len().to_string())
                .collect::<Vec<_>>()
                .join(" + "),
            a.trust.map_or("not measured yet".into(), |w| format!("{w:.3}"))
        );
        if !a.complete() {
            println!(
                "  incomplete: measure the {} pairs of round {} (plan parameters.next_round{}), then run again with --measured <archive of every image measured so far>",
                a.next_round.len(),
                a.rounds.len() - 1,
                args.next_round
                    .as_ref()
                    .map_or(String::new(), |p| format!(", and {}", p.display()))
            );
        }
        if let Some(path) = &args.next_round {
            let mut csv = String::from("theta_i,phi_i,theta_v,phi_v\n");
            for p in &a.next_round {
                let (i, v) = (layout.directions[p[0]], layout.directions[p[1]]);
                csv += &format!("{},{},{},{}\n", i.theta_deg, i.phi_deg, v.theta_deg, v.phi_deg);
            }
            std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let mut json = serde_json::json!({"pairs": plan.pairs.len(), "plan_s": plan_s, "load_s": load_s});
    if let Some(t) = target {
        json["target"] = serde_json::json!({
            "rmse": t.rmse,
            "reached": plan.parameters["stopped_early"],
            "round_estimates": round_estimates,
        });
    }
    if let Some(r) = &report {
        json["report"] = serde_json::to_value(r)?;
        if verbose {
            println!(
                "  candidates {}, after filtering {}, threshold scale {:.3}",
                r.candidates, r.after_filter, r.threshold_scale
            );
            for (i, (theta, fwhm, narrow)) in r.ring_peaks.iter().enumerate() {
                use planner::sampling::priors::{PeakSite, MAX_PEAK_HALF_WIDTH_IDX, MIN_PROMINENCE};
                let ev = r.ring_evidence.get(i);
                let lobe = ev.map_or(f64::NAN, |e| e.half_width_idx);
                let why = match ev {
                    None => String::new(),
                    Some(e) if e.site != PeakSite::Mirror && e.site != PeakSite::Retro => {
                        "; no prior (the slice peaks neither at mirror nor at retro)".into()
                    }
                    Some(e) if e.prominence.is_nan() || e.prominence < MIN_PROMINENCE => {
                        format!("; no prior (peak/median {:.2} < {MIN_PROMINENCE}: faint)", e.prominence)
                    }
                    Some(e) if e.half_width_idx.is_nan() => "; no prior (width unknown)".into(),
                    Some(e) if e.half_width_idx > MAX_PEAK_HALF_WIDTH_IDX => {
                        "; no prior (a lattice resolves it)".into()
                    }
                    Some(e) => format!("; {} prior (peak/median {:.2})", site_name(e.site), e.prominence),
                };
                println!(
                    "  ring θ={theta:>4}°: diagonal peak FWHM {fwhm:6.1}°{}; lobe {lobe:5.2} view steps each side{why}",
                    if *narrow { " (narrow)" } else { "" },
                );
            }
            let params = &plan.parameters;
            for (name, key) in [("mirror", "mirror_prior"), ("retro-reflection", "retro_prior")] {
                if let Some(p) = params.get(key).filter(|p| !p.is_null()) {
                    println!(
                        "  {name} prior: {} pairs, (ring, half-width) {}",
                        p["pairs"], p["rings_half_width"]
                    );
                }
            }
            if let Some(w) = params.get("model_weight").and_then(|w| w.as_f64()) {
                println!(
                    "  slice-model contrast {:.3}: greedy placement gets {:.0} % of its share",
                    params["model_contrast"].as_f64().unwrap_or(f64::NAN),
                    100.0 * w
                );
            }
            let fit = &params["lobe_fit"];
            if !fit.is_null() {
                println!(
                    "  lobe fitted to the slices: αx {:.3}, αy {:.3}, axis at {}°, kd {:.4}, ks {:.4}; {:.1} % of the slices' variance unexplained ({})",
                    fit["alpha_x"].as_f64().unwrap_or(f64::NAN),
                    fit["alpha_y"].as_f64().unwrap_or(f64::NAN),
                    fit["orientation_deg"],
                    fit["kd"].as_f64().unwrap_or(f64::NAN),
                    fit["ks"].as_f64().unwrap_or(f64::NAN),
                    100.0 * fit["unexplained"].as_f64().unwrap_or(f64::NAN),
                    if fit["trusted"] == true { "trusted" } else { "not trusted" }
                );
            }
            if let Some(ll) = params.get("lattice_layout").filter(|v| !v.is_null()) {
                // An all-lattice plan: which lattice the product model preferred.
                println!(
                    "  no greedy share: lattice laid {} (it interpolates the product model with {:.1} % error; farthest-point {:.1} %, regular {:.1} %)",
                    ll["chosen"].as_str().unwrap_or("?"),
                    100.0
                        * if ll["chosen"] == "regular" {
                            ll["product_error_regular"].as_f64().unwrap_or(f64::NAN)
                        } else {
                            ll["product_error_farthest_point"].as_f64().unwrap_or(f64::NAN)
                        },
                    100.0 * ll["product_error_farthest_point"].as_f64().unwrap_or(f64::NAN),
                    100.0 * ll["product_error_regular"].as_f64().unwrap_or(f64::NAN),
                );
            }
            if let Some(sb) = params.get("slice_basis").filter(|v| !v.is_null()) {
                // A low-contrast material: whether the basis fitted to the slices took the greedy's share.
                match sb.get("fallback").and_then(|v| v.as_str()) {
                    Some(why) => println!("  low slice contrast, no slice basis: {why}"),
                    None => println!(
                        "  low slice contrast: basis fitted to the slices (rank {}, ridge {:.0e}, cross-validated error {:.1} % of the slices' RMS); a lattice misses {:.1} % of the product model, so the basis gets {:.0} % of {}{}",
                        sb["rank"],
                        sb["ridge"].as_f64().unwrap_or(f64::NAN),
                        100.0 * sb["relative_cv_rmse"].as_f64().unwrap_or(f64::NAN),
                        100.0 * sb["product_lattice_error"].as_f64().unwrap_or(f64::NAN),
                        100.0 * sb["structure_weight"].as_f64().unwrap_or(f64::NAN),
                        if params["strategy"] == "adaptive" {
                            "the one-shot greedy's share (round 0's lattice shrinks by as much)"
                        } else {
                            "the greedy's share (the lattice fraction moves towards the trusted one by as much)"
                        },
                        if sb["used"] == true {
                            ""
                        } else if !matches!(
                            (sb["relative_cv_rmse"].as_f64(), sb["product_lattice_error"].as_f64()),
                            (Some(cv), Some(lattice)) if cv < lattice
                        ) {
                            // As `priors::basis_share`: no finite held-out error below the lattice's.
                            " (not used: it predicts the slices it did not see worse than that lattice would)"
                        } else {
                            " (not used: the contrast's share stands)"
                        }
                    ),
                }
            }
            // The one-shot plan lays 1 − (1 − f) · (the greedy's weight), so only
            // round 0's fraction is the lattice share itself.
            if params["strategy"] == "adaptive" {
                if let Some(f) = params.get("lattice_fraction_used").and_then(|v| v.as_f64()) {
                    println!(
                        "  round 0: lattice over {:.0} % of what the border and priors leave",
                        100.0 * f
                    );
                }
            }
            for (key, what) in [("greedy_on", "greedy placed on"), ("round1_model", "round 1 placed on")] {
                if let Some(on) = params.get(key).and_then(|v| v.as_str()) {
                    println!("  {what}: {on}");
                }
            }
            if let Some(fits) = params.get("round_fits").and_then(|v| v.as_array()) {
                // The adaptive basis rounds: each round's fit and the weight of each model.
                for (i, f) in fits.iter().enumerate() {
                    if let Some(why) = f.get("fallback").and_then(|v| v.as_str()) {
                        println!("  round {}: {why}", i + 1);
                        continue;
                    }
                    let channels: Vec<String> = f["channels"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|c| {
                            format!(
                                "{} (error {:.3e}, weight {:.2})",
                                c["model"].as_str().unwrap_or("?"),
                                c["error"].as_f64().unwrap_or(f64::NAN),
                                c["weight"].as_f64().unwrap_or(f64::NAN)
                            )
                        })
                        .collect();
                    println!(
                        "  round {}: basis fitted to {} pairs (rank {}, ridge {:.0e}); {}",
                        i + 1,
                        f["pairs"],
                        f["basis_rank"],
                        f["basis_ridge"].as_f64().unwrap_or(f64::NAN),
                        channels.join(", ")
                    );
                }
            }
            if let Some((before, after, moved)) = r.refinement {
                println!("  refinement: error {before:.4e} → {after:.4e}, {moved} samples moved");
            }
            for (step, s) in &r.timings {
                println!("  {:<55} {:8.1} ms", step, s * 1e3);
            }
        }
    }
    if verbose {
        if let Some(full) = &full {
            let first: Interpolation = args.interpolation.parse()?;
            let mut interps = vec![first];
            for other in [Interpolation::CUBIC, Interpolation::Linear] {
                if !interps.contains(&other) {
                    interps.push(other);
                }
            }
            let mut rows = Vec::new();
            println!(
                "  quality on {} (per-pixel RMSE; gains over a lattice of the same {} pairs):",
                args.input.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
                plan.pairs.len()
            );
            println!(
                "  {:<13} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8}",
                "interpolation", "floor", "ceiling", "plan", "ceiling dB", "plan dB", "share"
            );
            for interp in interps {
                let q = plan_quality(full, &plan, interp)?;
                println!(
                    "  {:<13} {:>10.5} {:>10.5} {:>10.5} {:>+10.2} {:>+10.2} {:>7.0}%",
                    q.interpolation,
                    q.floor_rmse,
                    q.ceiling_rmse,
                    q.plan_rmse,
                    q.ceiling_gain_db,
                    q.plan_gain_db,
                    100.0 * q.share_of_ceiling
                );
                rows.push(q);
            }
            if let Some(sc) = &scene {
                println!(
                    "  (over all pairs; this plan was made for scene {:?}, {} pairs used: score it there with `btf simulate --plan`)",
                    sc.name,
                    sc.used()
                );
            }
            json["quality"] = serde_json::to_value(rows)?;
        }
    }
    if let Some(path) = &args.report {
        std::fs::write(path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// How `-v` names a prior by its peak site.
fn site_name(site: planner::sampling::priors::PeakSite) -> &'static str {
    match site {
        planner::sampling::priors::PeakSite::Mirror => "mirror",
        planner::sampling::priors::PeakSite::Retro => "retro-reflection",
        planner::sampling::priors::PeakSite::Elsewhere => "no",
    }
}
