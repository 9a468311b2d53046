//! `btf estimate`: the cross-validated error of a plan's reconstruction,
//! from its measured images alone, against the true error of the
//! unmeasured pairs (docs/results/2026-12-15-error-estimate.md).

mod common;

use std::process::Command;

use btfeval::evaluate::plan_error;
use btfeval::reconstruct::ReconstructOptions;
use btfio::slices::cut_slices;
use btfio::{BtfArchive, Rect};
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::estimate::{estimate_error, EstimateConfig};
use planner::{plan_from_slices, Interpolation, PlannerConfig, SamplingPlan, ValueClamp};

/// The estimate of a plan's `interp` reconstruction from the truth's
/// planned images, and the true unmeasured-pair RMSE.
fn estimate_and_truth(
    truth: &FullBtf,
    plan: &SamplingPlan,
    interp: Interpolation,
) -> (planner::estimate::ErrorEstimate, f64) {
    let rect = Rect {
        x: 0,
        y: 0,
        width: truth.width,
        height: truth.height,
    };
    let samples = truth.tile_samples(&plan.pair_tuples(), rect);
    let est = estimate_error(
        &truth.layout,
        plan,
        &samples.data,
        rect.pixels(),
        interp,
        ValueClamp::Local,
        EstimateConfig::default(),
    )
    .unwrap();
    let opts = ReconstructOptions {
        interpolation: interp,
        ..ReconstructOptions::default()
    };
    (est, plan_error(truth, plan, &opts).unwrap().rmse_unmeasured)
}

#[test]
fn estimates_are_within_a_factor_1_5_of_the_truth_on_the_glazed_tile() {
    // Measured: 1.02–1.08× for the hybrid plan, 1.23–1.37× for a lattice;
    // plain cross-validation over-estimates the clustered plan 7–8×.
    let truth = FullBtf::load(
        &BtfArchive::open(common::shared_file("glazed-tile-32.ubo2003.zip"), None).unwrap(),
        DEFAULT_MEMORY_LIMIT,
    )
    .unwrap();
    let slices = cut_slices(&truth).unwrap();
    let hybrid = plan_from_slices(&slices, &truth.layout, &PlannerConfig::default())
        .unwrap()
        .0;
    let lattice = SamplingPlan::uniform(&truth.layout, hybrid.pairs.len());
    for (name, plan) in [("hybrid", &hybrid), ("lattice", &lattice)] {
        for interp in [Interpolation::CUBIC, Interpolation::Natural] {
            let (est, true_rmse) = estimate_and_truth(&truth, plan, interp);
            let ratio = est.estimated_rmse / true_rmse;
            println!("{name} {interp}: {est:?}, true {true_rmse:.5}, ratio {ratio:.2}");
            assert!((0.67..=1.5).contains(&ratio), "{name} {interp}: {ratio:.2}");
            if name == "hybrid" {
                assert!(
                    est.plain_rmse > 3.0 * true_rmse,
                    "plain cross-validation is biased here"
                );
            }
        }
    }
}

#[test]
fn the_command_picks_by_the_estimates_and_refuses_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::shared_file("leather-dark-32.ubo2003.zip");
    let plan = dir.path().join("plan.json");
    let btf = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_btf")).args(args).output().unwrap();
    let o = btf(&["plan", "--input", input.to_str().unwrap(), "-o", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = btf(&[
        "estimate",
        "-i",
        input.to_str().unwrap(),
        "-p",
        plan.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8(o.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let per = v["per_interpolation"].as_object().unwrap();
    // A hybrid plan: the interpolations and the two basis reconstructions.
    assert_eq!(per.len(), 5, "{v}");
    let best_of = |basis: bool| {
        per.iter()
            .filter(|(k, _)| k.starts_with("basis") == basis)
            .min_by(|a, b| a.1.as_f64().unwrap().total_cmp(&b.1.as_f64().unwrap()))
            .unwrap()
    };
    let (i, b) = (best_of(false), best_of(true));
    // A basis must beat the best interpolation's estimate by the margin;
    // else the interpolation the plan was placed for stays unless a lower
    // one is lower in 95 % of the resamples.
    assert_eq!(v["placed_for"], "cubic-local", "{v}");
    let lower = v["lower_than_placed_for"].as_object().unwrap();
    for (k, share) in lower {
        assert!(per[k].as_f64().unwrap() < per["cubic-local"].as_f64().unwrap(), "{v}");
        assert!(share.is_null() || (0.0..=1.0).contains(&share.as_f64().unwrap()), "{v}");
    }
    // (A lower one without resamples to weigh counts as clear.)
    let clear = |k: &str| lower.get(k).is_some_and(|s| s.as_f64().is_none_or(|s| s >= 0.95));
    let interp = per
        .iter()
        .filter(|(k, _)| *k == "cubic-local" || clear(k))
        .min_by(|a, b| a.1.as_f64().unwrap().total_cmp(&b.1.as_f64().unwrap()))
        .unwrap();
    let best = if b.1.as_f64().unwrap() <= 0.8 * i.1.as_f64().unwrap() {
        b
    } else {
        interp
    };
    assert_eq!(v["interpolation"], best.0.as_str(), "{v}");
    assert_eq!(v["estimated_rmse"], *best.1);
    assert_eq!(v["folds"], 10);
    assert!(v["seconds"].as_f64().unwrap() > 0.0);
    // reconstruct --interpolation auto reconstructs with the same choice.
    let out_dir = dir.path().join("rec");
    let o = btf(&[
        "reconstruct",
        "-i",
        input.to_str().unwrap(),
        "-p",
        plan.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--interpolation",
        "auto",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let chosen = v["interpolation"].as_str().unwrap();
    assert!(text.starts_with(&format!("auto: {chosen} ")), "{text}");
    assert!(text.contains(&format!("with {chosen} in")), "{text}");
    // Bad options are refused with a message naming them.
    for (option, value) in [("--folds", "1"), ("--interpolation", "cubik")] {
        let o = btf(&[
            "estimate",
            "-i",
            input.to_str().unwrap(),
            "-p",
            plan.to_str().unwrap(),
            option,
            value,
        ]);
        assert!(!o.status.success(), "{option} {value}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(option) || err.contains(value), "{option} {value}: {err}");
    }
}

/// The estimate is printed where a lab needs it: after `reconstruct`
/// (beside the truth with --reference) and in `simulate` beside the
/// scene-free figures; the printed ratio is the estimate over the truth.
#[test]
fn reconstruct_and_simulate_report_the_estimate_beside_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::shared_file("leather-dark-32.ubo2003.zip");
    let plan = dir.path().join("plan.json");
    let btf = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_btf")).args(args).output().unwrap();
    let o = btf(&["plan", "--input", input.to_str().unwrap(), "-o", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out_dir = dir.path().join("rec");
    let o = btf(&[
        "reconstruct",
        "-i",
        input.to_str().unwrap(),
        "-p",
        plan.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--reference",
        input.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        // auto (the default) says what it chose, then the choice's estimate.
        text.contains("auto: ") && text.contains("estimated RMSE of the unmeasured pairs with "),
        "{text}"
    );
    let ratio: f64 = text
        .split("× the truth")
        .next()
        .and_then(|s| s.rsplit(", ").next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no ratio in {text}"));
    assert!((0.5..=2.0).contains(&ratio), "estimate / truth = {ratio}: {text}");
    let o = btf(&[
        "simulate",
        "--input",
        input.to_str().unwrap(),
        "--plan",
        plan.to_str().unwrap(),
        "--render-size",
        "16",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // With --json stdout is the JSON alone; the summary goes to stderr.
    let (out, err) = (String::from_utf8(o.stdout).unwrap(), String::from_utf8_lossy(&o.stderr));
    assert!(err.contains("whole BTF (every pixel and pair)"), "{err}");
    assert_eq!(out.lines().count(), 1, "{out}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let b = &v["btf"];
    let r = b["estimate_over_true"].as_f64().unwrap();
    assert!((0.5..=2.0).contains(&r), "{b}");
    assert!(
        b["rmse_unmeasured"].as_f64().unwrap() > 0.0 && b["rmse"].as_f64().unwrap() > 0.0,
        "{b}"
    );
}

fn btf_cmd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_btf"))
        .args(args)
        .output()
        .expect("run btf")
}

/// `plan --strategy adaptive --target-rmse`: measuring stops once the
/// estimate reaches the target; the true error of the plan is within 1.25×
/// the target, with fewer pairs than the cap, and a same-size lattice is
/// far from it.
#[test]
fn an_adaptive_plan_stops_at_a_quality_target() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::shared_file("glazed-tile-32.ubo2003.zip");
    let plan_path = dir.path().join("plan.json");
    let report = dir.path().join("report.json");
    let target = 0.025;
    let o = btf_cmd(&[
        "plan",
        "--input",
        input.to_str().unwrap(),
        "--strategy",
        "adaptive",
        "--target-rmse",
        &target.to_string(),
        "--output",
        plan_path.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("target RMSE 0.02500") && stdout.contains("reached with"),
        "{stdout}"
    );
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["target"]["reached"], true, "{r}");
    let rounds = r["target"]["round_estimates"].as_array().unwrap();
    let (n, est) = (
        rounds.last().unwrap()[0].as_u64().unwrap(),
        rounds.last().unwrap()[1].as_f64().unwrap(),
    );
    assert!(est <= btfio::measured::TARGET_MARGIN * target, "{r}");
    let plan = SamplingPlan::from_json(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    assert_eq!(plan.pairs.len() as u64, n);
    assert!(
        plan.pairs.len() < 1968,
        "stopped before the 30 % cap: {}",
        plan.pairs.len()
    );
    let truth = FullBtf::load(&BtfArchive::open(&input, None).unwrap(), DEFAULT_MEMORY_LIMIT).unwrap();
    let opts = ReconstructOptions::default();
    let true_rmse = plan_error(&truth, &plan, &opts).unwrap().rmse_unmeasured;
    assert!(true_rmse <= 1.25 * target, "true {true_rmse} for target {target}");
    let lattice = plan_error(&truth, &SamplingPlan::uniform(&truth.layout, plan.pairs.len()), &opts)
        .unwrap()
        .rmse_unmeasured;
    assert!(lattice > 2.0 * true_rmse, "lattice {lattice} vs plan {true_rmse}");
    // A one-shot plan has no measured images to check a target against.
    let e = btf_cmd(&[
        "plan",
        "--input",
        input.to_str().unwrap(),
        "--target-rmse",
        "0.02",
        "-o",
        plan_path.to_str().unwrap(),
    ]);
    assert!(!e.status.success());
    let msg = String::from_utf8_lossy(&e.stderr);
    assert!(msg.contains("need --strategy adaptive"), "{msg}");
    let e = btf_cmd(&[
        "plan",
        "--input",
        input.to_str().unwrap(),
        "--strategy",
        "adaptive",
        "--target-psnr",
        "nan",
        "-o",
        plan_path.to_str().unwrap(),
    ]);
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("--target-psnr"));
}

/// Issue 14's bound on the shared materials, with validation pairs: every
/// plan of the table at 12 % (hybrid, adaptive, lattice, random) and 64
/// validation pairs on top (seed 1), linear, natural and cubic-local: the
/// estimate (the geometric mean of cross-validation and the validation
/// pairs) is within 0.67–1.5× of the true unmeasured-pair RMSE, and `auto`
/// picks one within 0.3 dB of the truly best
/// (docs/results/2026-12-17-validation-pairs.md,
/// docs/results/2026-12-18-auto-choice.md, `estimate_table --validation 64`).
#[test]
fn with_validation_pairs_the_estimate_is_within_1_5_and_auto_within_0_3_db_on_every_shared_material() {
    let mut worst = (f64::MAX, 0.0f64);
    for f in [
        "glazed-tile-32.ubo2003.zip",
        "glazed-tile-32.exr.zip",
        "leather-dark-32.ubo2003.zip",
        "weave-gold-32.ubo2003.zip",
        "weave-gold-16.exr.zip",
    ] {
        let truth = FullBtf::load(
            &BtfArchive::open(common::shared_file(f), None).unwrap(),
            DEFAULT_MEMORY_LIMIT,
        )
        .unwrap();
        let slices = cut_slices(&truth).unwrap();
        let n = truth.layout.len();
        let count = (0.12 * (n * n) as f64).round() as usize;
        let cfg = PlannerConfig {
            target_samples: Some(count),
            ..PlannerConfig::default()
        };
        let plans = [
            (
                "hybrid",
                plan_from_slices(
                    &slices,
                    &truth.layout,
                    &btfio::measured::planner_config(&cfg, &truth.layout, &slices).unwrap(),
                )
                .unwrap()
                .0,
            ),
            (
                "adaptive",
                btfeval::simulate::adaptive_from_truth(&slices, &truth, &cfg)
                    .unwrap()
                    .plan,
            ),
            ("uniform", SamplingPlan::uniform(&truth.layout, count)),
            ("random", SamplingPlan::random(&truth.layout, count, 7)),
        ];
        for (name, plan) in plans {
            let placed = plan.pairs.len();
            let plan = plan.with_validation(&truth.layout, 64, 1).unwrap();
            assert_eq!(plan.pairs.len(), placed + 64);
            let mut estimates = Vec::new();
            let mut trues = Vec::new();
            for interp in [Interpolation::Linear, Interpolation::Natural, Interpolation::CUBIC] {
                let (est, true_rmse) = estimate_and_truth(&truth, &plan, interp);
                assert_eq!(est.validation_pairs, 64);
                let ratio = est.estimated_rmse / true_rmse;
                println!(
                    "{f} {name} {interp}: {ratio:.2} (cv {:.2}, validation {:.2})",
                    est.cv_rmse / true_rmse,
                    est.validation_rmse.unwrap() / true_rmse
                );
                assert!(
                    (0.67..=1.5).contains(&ratio),
                    "{f} {name} {interp}: estimate / truth {ratio:.2}"
                );
                worst = (worst.0.min(ratio), worst.1.max(ratio));
                trues.push((interp.to_string(), true_rmse));
                estimates.push(est);
            }
            // auto (the plan's interpolation unless another is clearly
            // better) within 0.3 dB of the truly best interpolation.
            let chosen =
                &planner::estimate::auto_choice(&estimates, planner::estimate::placed_for(&plan)).interpolation;
            let best = trues.iter().map(|t| t.1).fold(f64::MAX, f64::min);
            let picked = trues.iter().find(|t| &t.0 == chosen).unwrap().1;
            let loss = 20.0 * (picked / best).log10();
            assert!(
                loss <= 0.3,
                "{f} {name}: auto picked {chosen}, {loss:.2} dB worse than the best ({trues:?})"
            );
        }
    }
    println!("estimate / truth between {:.2} and {:.2}", worst.0, worst.1);
}

/// `btf plan --validation-pairs K` draws K pairs outside the plan (the
/// count grows by K), `btf estimate` says it used them, and more than the
/// plan leaves unmeasured are refused.
#[test]
fn the_cli_draws_validation_pairs_and_the_estimate_uses_them() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::shared_file("glazed-tile-32.ubo2003.zip");
    let (plain, with) = (dir.path().join("plain.json"), dir.path().join("with.json"));
    let pairs = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    for (path, extra) in [(&plain, None), (&with, Some("48"))] {
        let mut args = vec!["plan", "--input", input.to_str().unwrap(), "-o", path.to_str().unwrap()];
        if let Some(k) = extra {
            args.extend(["--validation-pairs", k]);
        }
        let o = btf_cmd(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains(&format!("{} for validation", extra.unwrap_or("0"))),
            "{text}"
        );
    }
    let (a, b) = (pairs(&plain), pairs(&with));
    assert_eq!(
        b["pairs"].as_array().unwrap().len(),
        a["pairs"].as_array().unwrap().len() + 48
    );
    assert_eq!(b["validation"].as_array().unwrap().len(), 48);
    assert!(a.get("validation").is_none());
    let o = btf_cmd(&[
        "estimate",
        "-i",
        input.to_str().unwrap(),
        "-p",
        with.to_str().unwrap(),
        "--interpolation",
        "natural",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8(o.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(v["method"], "cross-validation-and-validation", "{v}");
    assert_eq!(v["validation_pairs"], 48);
    let (cv, val) = (
        v["cv_rmse"]["natural"].as_f64().unwrap(),
        v["validation_rmse"]["natural"].as_f64().unwrap(),
    );
    assert!(
        (v["estimated_rmse"].as_f64().unwrap() - (cv * val).sqrt()).abs() < 1e-12,
        "{v}"
    );
    // The plain plan: cross-validation alone.
    let o = btf_cmd(&[
        "estimate",
        "-i",
        input.to_str().unwrap(),
        "-p",
        plain.to_str().unwrap(),
        "--interpolation",
        "natural",
        "--json",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8(o.stdout).unwrap().lines().last().unwrap()).unwrap();
    assert_eq!(
        (v["method"].as_str(), v["validation_pairs"].as_u64()),
        (Some("cross-validation"), Some(0)),
        "{v}"
    );
    // More validation pairs than the plan leaves unmeasured are refused.
    let o = btf_cmd(&[
        "plan",
        "--strategy",
        "all",
        "--layout",
        "ubo2003",
        "-o",
        dir.path().join("x.json").to_str().unwrap(),
        "--validation-pairs",
        "5",
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("leaves only 0 pairs unmeasured"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The case the paired test is for: the broad procedural material (seed 2,
/// 24 px), its hybrid plan at 30 % of the pairs with 64 validation pairs
/// (as `estimate_table --validation 64`). Natural is estimated a little
/// below cubic-local, which is truly 0.93 dB better: the lowest estimate
/// takes natural; `auto` keeps the cubic-local the plan was placed for
/// (docs/results/2026-12-18-auto-choice.md; seed 3 there, whose plan since
/// the lobe-extent prior, 2026-12-18-lobe-extent.md, no longer has the
/// estimates in that order).
#[test]
fn auto_keeps_the_plans_interpolation_where_a_lower_estimate_is_within_the_noise() {
    let synth = (btfeval::MaterialSpec {
        size: 24,
        seed: 2,
        material: btfeval::SynthPreset::Broad,
        ..btfeval::MaterialSpec::default()
    })
    .synthesise()
    .unwrap();
    let truth = FullBtf::from_synth(&synth).unwrap();
    let slices = cut_slices(&truth).unwrap();
    let n = truth.layout.len();
    let cfg = PlannerConfig {
        target_samples: Some((0.3 * (n * n) as f64).round() as usize),
        ..PlannerConfig::default()
    };
    let cfg = btfio::measured::planner_config(&cfg, &truth.layout, &slices).unwrap();
    let plan = plan_from_slices(&slices, &truth.layout, &cfg)
        .unwrap()
        .0
        .with_validation(&truth.layout, 64, 1)
        .unwrap();
    let (mut estimates, mut trues) = (Vec::new(), Vec::new());
    for interp in [Interpolation::Natural, Interpolation::CUBIC] {
        let (est, t) = estimate_and_truth(&truth, &plan, interp);
        estimates.push(est);
        trues.push(t);
    }
    assert!(
        estimates[0].estimated_rmse < estimates[1].estimated_rmse,
        "{estimates:?}"
    );
    assert!(
        20.0 * (trues[0] / trues[1]).log10() > 0.3,
        "cubic-local truly better: {trues:?}"
    );
    let share =
        planner::estimate::paired_win_share(&estimates[0], &estimates[1], planner::estimate::AUTO_REPLICATES).unwrap();
    assert!(share < planner::estimate::AUTO_CONFIDENCE, "{share}");
    let chosen = planner::estimate::auto_choice(&estimates, planner::estimate::placed_for(&plan));
    assert_eq!(chosen.interpolation, "cubic-local");
}
