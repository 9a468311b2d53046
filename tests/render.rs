//! Renderings and the simulated measurement: rendering directly from the
//! sparse samples equals rendering the reconstructed BTF, and the `all`
//! strategy has zero error.

mod common;

use btfeval::reconstruct::{compile, ReconstructOptions};
use btfeval::render::{render, BtfLookup, DirectionInterpolator, SparseLookup};
use btfio::synth::{SynthParams, SyntheticBtf};
use btfio::FullBtf;
use btfio::Rect;
use planner::{Layout, SamplingPlan};

#[test]
fn direct_sparse_rendering_equals_rendering_the_reconstruction() {
    let s = SyntheticBtf::new(
        SynthParams {
            size: 8,
            ..Default::default()
        },
        Layout::ubo2003(),
    );
    let truth = FullBtf::from_synth(&s).unwrap();
    let plan = SamplingPlan::uniform(&truth.layout, 1200);
    // A basis learned from the material itself, for the basis variant.
    let (basis, _) = planner::basis::learn(
        &truth.layout,
        &btfeval::basis::rows_of(&truth, 1),
        planner::basis::LearnConfig {
            k: 16,
            ..Default::default()
        },
    )
    .unwrap();
    let fit = planner::basis::BasisFit {
        basis: std::sync::Arc::new(basis),
        rank: 12,
        ridge: 1e-3,
    };
    for opts in [
        ReconstructOptions::default(),
        ReconstructOptions {
            interpolation: planner::Interpolation::BasisResidual,
            basis: Some(fit.clone()),
            ..ReconstructOptions::default()
        },
    ] {
        check_direct_rendering(&truth, &plan, &opts);
    }
}

fn check_direct_rendering(truth: &FullBtf, plan: &SamplingPlan, opts: &ReconstructOptions) {
    let (plan, opts) = (plan.clone(), opts.clone());
    let rec = btfeval::evaluate::reconstruct_from_truth(truth, &plan, &opts).unwrap();
    let dirs = DirectionInterpolator::new(&truth.layout).unwrap();
    let op = compile(&plan, &truth.layout, &opts).unwrap();
    let samples = truth.tile_samples(&plan.pair_tuples(), Rect::full(8, 8));
    let mut sparse = SparseLookup::new(&op, &samples.data, &truth.layout, (8, 8));
    let mut full: &FullBtf = &rec;
    for light in 0..4 {
        let a = render(&mut full as &mut dyn BtfLookup, &dirs, 48, light);
        let b = render(&mut sparse, &dirs, 48, light);
        let peak = a.data.iter().fold(0.0f64, |m, &v| m.max(v));
        assert!(peak > 0.0, "light {light} lights the sphere");
        for (x, y) in a.data.iter().zip(&b.data) {
            assert!(
                (x - y).abs() <= 1e-5 * peak,
                "{}, light {light}: {x} vs {y}",
                opts.interpolation
            );
        }
    }
    let total = 6561 * 64;
    assert!(
        sparse.evaluated() < total / 2,
        "only touched values: {} of {total}",
        sparse.evaluated()
    );
}

/// Runs `btf` (a `simulate … --json` call) and parses its stdout, which
/// is one JSON object and nothing else (the summary goes to stderr).
fn simulate_json(args: &[&str], more: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_btf"))
        .args(args)
        .args(more)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "stdout holds only the JSON: {text}");
    serde_json::from_str(text.trim()).unwrap()
}

#[test]
fn simulate_all_has_zero_error_and_reports_json() {
    let v = simulate_json(
        &[
            "simulate",
            "--size",
            "6",
            "--strategy",
            "all",
            "--render-size",
            "32",
            "--json",
        ],
        &[],
    );
    assert_eq!(v["render"]["mse"], 0.0);
    assert!(v["render"]["psnr"].is_null());
    assert_eq!(v["mean_abrdf"]["mse"], 0.0);
    for k in ["strategy", "samples", "timing"] {
        assert!(!v[k].is_null(), "{k}");
    }
    assert!(v["timing"]["pixels_per_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn simulate_with_a_sparse_plan_reports_finite_errors() {
    let dir = tempfile::tempdir().unwrap();
    let v = simulate_json(
        &[
            "simulate",
            "--size",
            "6",
            "--strategy",
            "uniform",
            "--samples",
            "900",
            "--render-size",
            "32",
            "--json",
        ],
        &["--report", dir.path().to_str().unwrap()],
    );
    let r = &v["render"];
    assert!(r["mse"].as_f64().unwrap() > 0.0 && r["psnr"].as_f64().unwrap().is_finite());
    assert!((0.0..=1.0).contains(&r["ssim"].as_f64().unwrap()));
    for f in [
        "report.json",
        "sampling-pattern.png",
        "render-left-original.png",
        "render-left-difference-x10.png",
    ] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
    // The figures: labelled sheets and maps with a colour bar, linked from report.md
    // (they need a TrueType font: present on the CI machines).
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    let figures = btf::figures::font_available();
    for (f, min_size) in [
        ("render-sheet.png", (700, 1000)),
        ("render-error-maps.png", (1000, 300)),
        ("abrdf-error-map.png", (400, 300)),
    ]
    .into_iter()
    .filter(|_| figures)
    {
        let img = btfeval::metrics::Rgb8Image::read_png(&dir.path().join(f)).unwrap();
        assert!(
            img.width >= min_size.0 && img.height >= min_size.1,
            "{f}: {}×{}",
            img.width,
            img.height
        );
        assert!(md.contains(&format!("]({f})")), "report.md links {f}:\n{md}");
        let colours: std::collections::BTreeSet<&[u8]> = img.data.chunks_exact(3).collect();
        assert!(colours.len() > 50, "{f} holds {} colours", colours.len());
    }
    // Both kinds of figure, with their numbers.
    assert!(
        md.contains("Scene-free") && md.contains("| MSE | PSNR | ΔE76 | ΔE2000 | SSIM |"),
        "{md}"
    );
    let rmse = v["btf"]["rmse"].as_f64().unwrap();
    assert!(md.contains(&format!("{rmse:.5}")), "{md}");
}

/// `--interpolation auto` in `simulate` and `render` takes the choice
/// `btf estimate --interpolation auto` makes from the same planned images.
#[test]
fn simulate_and_render_take_auto_as_estimate_chooses() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::shared_file("glazed-tile-32.ubo2003.zip");
    let input = input.to_str().unwrap();
    let plan = dir.path().join("plan.json");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_btf"))
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        o
    };
    run(&[
        "plan",
        "--input",
        input,
        "--scene",
        "none",
        "-o",
        plan.to_str().unwrap(),
    ]);
    let est: serde_json::Value = serde_json::from_slice(
        run(&[
            "estimate",
            "--input",
            input,
            "--plan",
            plan.to_str().unwrap(),
            "--interpolation",
            "auto",
            "--json",
        ])
        .stdout
        .rsplit(|&b| b == b'\n')
        .find(|l| !l.is_empty())
        .unwrap(),
    )
    .unwrap();
    let chosen = est["interpolation"].as_str().unwrap();
    let v = simulate_json(
        &[
            "simulate",
            "--input",
            input,
            "--plan",
            plan.to_str().unwrap(),
            "--interpolation",
            "auto",
        ],
        &["--render-size", "16", "--json"],
    );
    assert_eq!(v["interpolation"], chosen, "{v}");
    let out = run(&[
        "render",
        "--input",
        input,
        "--plan",
        plan.to_str().unwrap(),
        "--interpolation",
        "auto",
        "--size",
        "16",
        "--output",
        dir.path().join("r").to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("auto: {chosen} ")), "{text}");
}
