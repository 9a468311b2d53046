//! The learned-basis reconstruction against what it must do on data whose
//! answer is known: ABRDFs that are combinations of a few fixed vectors.

use std::sync::Arc;

use planner::basis::{choose_fit, design::plan_for_basis, learn, BasisFit, LearnConfig};
use planner::{Interpolation, Layout, OutsideHull, ValueClamp};

fn layout() -> Layout {
    Layout::from_ring_spec("rings", &[(0.0, 1), (25.0, 6), (50.0, 10), (75.0, 12)]).unwrap()
}

/// Generator j of a smooth-plus-peaked family over the pairs.
fn g(j: usize, p: usize, np: usize) -> f64 {
    let x = p as f64 / np as f64;
    match j {
        0 => 1.0 + 0.2 * x,
        1 => (-(x - 0.3).powi(2) / 0.002).exp(),
        2 => (x * 9.0).sin() * 0.3 + 0.3,
        _ => (-(x - 0.7).powi(2) / 0.01).exp(),
    }
}

fn abrdf(c: [f64; 4], np: usize) -> Vec<f32> {
    (0..np)
        .map(|p| (0..4).map(|j| c[j] * g(j, p, np)).sum::<f64>() as f32)
        .collect()
}

#[test]
fn a_basis_spanning_the_material_reconstructs_it_and_keeps_measured_values() {
    let layout = layout();
    let n = layout.len();
    let np = n * n;
    // Library: 60 random combinations (non-negative).
    let mut rows = Vec::new();
    for r in 0..60 {
        let t = r as f64;
        rows.extend(abrdf(
            [
                0.5 + (t * 0.37).sin().abs(),
                (t * 0.71).cos().abs(),
                0.2 + (t * 1.3).sin().abs(),
                (t * 0.53).sin().abs(),
            ],
            np,
        ));
    }
    let (basis, _) = learn(
        &layout,
        &rows,
        LearnConfig {
            k: 8,
            ..LearnConfig::default()
        },
    )
    .unwrap();
    let basis = Arc::new(basis);
    let plan = plan_for_basis(&layout, &basis, 8, 120).unwrap();
    assert_eq!(plan.pairs.len(), 120);
    // Three "pixels" not in the library.
    let truth: Vec<Vec<f32>> = [[1.2, 0.4, 0.9, 0.1], [0.3, 1.5, 0.2, 0.8], [0.8, 0.0, 0.6, 1.1]]
        .iter()
        .map(|c| abrdf(*c, np))
        .collect();
    let idx: Vec<usize> = plan.pairs.iter().map(|p| p[0] * n + p[1]).collect();
    // One pixel, three channels = the three ABRDFs.
    let mut samples = vec![0f32; idx.len() * 3];
    for (k, &p) in idx.iter().enumerate() {
        for c in 0..3 {
            samples[k * 3 + c] = truth[c][p];
        }
    }
    let fit = BasisFit {
        basis: basis.clone(),
        rank: 4,
        ridge: 1e-8,
    };
    for interp in [Interpolation::Basis, Interpolation::BasisResidual] {
        let op = plan
            .compile_operator_with_basis(&layout, interp, OutsideHull::Error, ValueClamp::Local, Some(&fit))
            .unwrap();
        assert_eq!(op.clamp, ValueClamp::NonNegative, "a basis clamps only negatives");
        let mut out = vec![0f32; np * 3];
        op.apply_tile(&samples, 3, &mut out).unwrap();
        let mut out64 = vec![0f64; np * 3];
        let s64: Vec<f64> = samples.iter().map(|&v| v as f64).collect();
        op.apply_f64(&s64, 3, &mut out64);
        let mut worst = 0f64;
        for p in 0..np {
            for c in 0..3 {
                let (a, b) = (out[p * 3 + c] as f64, out64[p * 3 + c]);
                assert!(
                    (a - b).abs() < 1e-4 * (1.0 + b.abs()),
                    "{interp} tile {a} vs f64 {b} at pair {p}"
                );
                worst = worst.max((a - truth[c][p] as f64).abs());
            }
        }
        assert!(
            worst < 2e-3,
            "{interp}: the spanned material comes back (worst {worst})"
        );
        for (k, &p) in idx.iter().enumerate() {
            for c in 0..3 {
                assert_eq!(
                    out[p * 3 + c],
                    samples[k * 3 + c],
                    "{interp}: measured pair {p} is kept exactly"
                );
            }
        }
    }
    // Cross-validation on the same samples chooses a rank that spans it.
    let choice = choose_fit(basis.clone(), &layout, &plan, &samples, 1).unwrap();
    assert!(choice.cv_rmse < 1e-2, "{:?}", choice.grid);
    // Without a fit, a basis reconstruction is refused by name.
    let e = plan
        .compile_operator(&layout, Interpolation::Basis, OutsideHull::Error, ValueClamp::Local)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("needs a learned basis"), "{e}");
    // A basis for another layout is refused.
    let other = Layout::from_ring_spec("rings", &[(0.0, 1), (45.0, 8)]).unwrap();
    let e = basis.check_layout(&other).unwrap_err().to_string();
    assert!(e.contains("btf basis learn"), "{e}");
}
