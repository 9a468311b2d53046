//! The Rust interpolation against scipy's `CloughTocher2DInterpolator`
//! (tests/reference/check_clough_tocher.py), on random scattered points
//! and on a realistic 81×81 plan carrying the mean ABRDF of a shared
//! material. Positions are in general position (the plan is jittered by
//! ±0.05) so that the Delaunay triangulation is unique (SPEC §7).

mod common;

use common::{run_python, shared_file, Rng};
use planner::interp::clough_tocher::estimate_gradients;
use planner::interp::triangulation::SampleTriangulation;
use planner::{GradientEstimator, Interpolation, InterpolationOperator, Layout, OutsideHull, SamplingPlan, ValueClamp};
use serde_json::{json, Value};

struct Case {
    points: Vec<[f64; 2]>,
    values: Vec<f64>, // n × ch
    ch: usize,
    queries: Vec<[f64; 2]>,
    truth: Option<Vec<f64>>,
}

fn run_case(case: &Case) -> Value {
    let tri = SampleTriangulation::new(&case.points).unwrap();
    let build = |m| {
        InterpolationOperator::build(&case.points, &case.queries, m, OutsideHull::Nearest)
            .unwrap()
            .with_clamp(ValueClamp::None)
    };
    let mut rust_global = vec![0.0; case.queries.len() * case.ch];
    build(Interpolation::Cubic(GradientEstimator::Global)).apply_f64(&case.values, case.ch, &mut rust_global);
    let mut rust_local = vec![0.0; case.queries.len() * case.ch];
    build(Interpolation::Cubic(GradientEstimator::Local)).apply_f64(&case.values, case.ch, &mut rust_local);
    let rows = |v: &[f64]| v.chunks(case.ch).map(|c| c.to_vec()).collect::<Vec<_>>();
    let grads = |e| {
        estimate_gradients(&tri, e, &case.values, case.ch)
            .unwrap()
            .chunks(case.ch)
            .map(|c| c.to_vec())
            .collect::<Vec<_>>()
    };
    let mut doc = json!({
        "points": case.points,
        "values": rows(&case.values),
        "queries": case.queries,
        "triangles": tri.triangles,
        "global_gradients": grads(GradientEstimator::Global),
        "local_gradients": grads(GradientEstimator::Local),
        "rust_global": rows(&rust_global),
        "rust_local": rows(&rust_local),
    });
    if let Some(t) = &case.truth {
        doc["truth"] = json!(rows(t));
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.json");
    std::fs::write(&path, doc.to_string()).unwrap();
    let out = run_python("check_clough_tocher.py", &[path.to_str().unwrap()]);
    let summary: Value = serde_json::from_str(out.trim()).unwrap();
    println!("{summary:#}");
    summary
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} missing in {v}"))
}

fn assert_matches_scipy(s: &Value) {
    assert_eq!(
        s["same_triangulation"],
        json!(true),
        "general-position points: one Delaunay triangulation"
    );
    let range = f(s, "value_range");
    // scipy's global estimator, run to convergence, and our exact solve.
    assert!(
        f(s, "global_gradient_max_abs") <= 1e-6 * f(s, "global_gradient_scale"),
        "gradients {s}"
    );
    assert!(f(s, "global_value_max_abs") <= 1e-6 * range, "global values {s}");
    // The element alone (same gradients injected into scipy): round-off only.
    assert!(f(s, "element_value_max_abs") <= 1e-9 * range, "element {s}");
}

#[test]
fn random_scattered_points_match_scipy() {
    let mut rng = Rng(7);
    let points: Vec<[f64; 2]> = (0..300).map(|_| [rng.next() * 10.0, rng.next() * 10.0]).collect();
    let ch = 3;
    let values: Vec<f64> = points
        .iter()
        .flat_map(|p| {
            [
                (p[0] * 0.7).sin() * (p[1] * 0.4).cos(),
                (-(p[0] - 5.0).powi(2) / 4.0 - (p[1] - 5.0).powi(2) / 9.0).exp() * 10.0,
                p[0] * 0.1 + p[1] * p[1] * 0.02,
            ]
        })
        .collect();
    let queries: Vec<[f64; 2]> = (0..2000).map(|_| [rng.next() * 10.0, rng.next() * 10.0]).collect();
    let s = run_case(&Case {
        points,
        values,
        ch,
        queries,
        truth: None,
    });
    assert!(f(&s, "n_queries_inside") > 1500.0);
    assert_matches_scipy(&s);
}

#[test]
fn realistic_plan_with_shared_mean_abrdf_matches_scipy() {
    // Mean ABRDF (RGB) of the HDR weave over all its pixels.
    let archive = btfio::BtfArchive::open(shared_file("weave-gold-16.exr.zip"), None).unwrap();
    let n = archive.layout().len();
    let mut mean = vec![0.0f64; n * n * 3];
    for l in 0..n {
        for v in 0..n {
            let img = archive.read_image(l, v).unwrap();
            let px = (img.width * img.height) as f64;
            for c in 0..3 {
                mean[(l * n + v) * 3 + c] = img.data.iter().skip(c).step_by(3).map(|&x| x as f64).sum::<f64>() / px;
            }
        }
    }
    let plan = SamplingPlan::uniform(&Layout::ubo2003(), 1500);
    assert!(plan.pairs.len().abs_diff(1500) < 100);
    let mut rng = Rng(11);
    let points: Vec<[f64; 2]> = plan
        .pairs
        .iter()
        .map(|p| {
            [
                p[1] as f64 + (rng.next() - 0.5) * 0.1,
                p[0] as f64 + (rng.next() - 0.5) * 0.1,
            ]
        })
        .collect();
    let values: Vec<f64> = plan
        .pairs
        .iter()
        .flat_map(|p| (0..3).map(move |c| (p[0] * n + p[1]) * 3 + c))
        .map(|i| mean[i])
        .collect();
    let queries: Vec<[f64; 2]> = (0..n).flat_map(|l| (0..n).map(move |v| [v as f64, l as f64])).collect();
    let s = run_case(&Case {
        points,
        values,
        ch: 3,
        queries,
        truth: Some(mean),
    });
    assert_matches_scipy(&s);
    // The local estimator is a different (documented) estimator: it may
    // differ from scipy's, but must be as accurate against the truth
    // (docs/decisions/2026-12-14-gradient-estimator.md records the figures).
    assert!(
        f(&s, "local_rmse_vs_truth") <= 1.25 * f(&s, "scipy_rmse_vs_truth"),
        "local estimator much worse than scipy's: {s}"
    );
}
