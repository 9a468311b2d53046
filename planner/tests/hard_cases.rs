//! SPEC §10 hard cases for the interpolation operators: each gives a clear
//! error or a finite, bounded result.

use planner::plan::border_samples;
use planner::{GradientEstimator, Interpolation, InterpolationOperator, OutsideHull, ValueClamp};

const SCHEMES: [Interpolation; 4] = [
    Interpolation::Linear,
    Interpolation::Natural,
    Interpolation::Cubic(GradientEstimator::Local),
    Interpolation::Cubic(GradientEstimator::Global),
];

fn lattice_with_border(n: usize, step: usize) -> Vec<(usize, usize)> {
    let mut pairs: Vec<(usize, usize)> = border_samples(n, n, 40).into_iter().map(|p| (p[0], p[1])).collect();
    for l in (step..n - 1).step_by(step) {
        for v in (step..n - 1).step_by(step) {
            pairs.push((l, v));
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    pairs
}

fn run(op: &InterpolationOperator, s: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; op.n_targets()];
    op.apply_f64(s, 1, &mut out);
    out
}

#[test]
fn hdr_values_spanning_eight_decades_stay_finite_and_within_the_sample_range() {
    let n = 81;
    let pairs = lattice_with_border(n, 5);
    // Log-uniform values in 1e-4 .. 1e4, with a sharp 1e4 peak region.
    let s: Vec<f64> = pairs
        .iter()
        .map(|&(l, v)| {
            let t = ((l * 31 + v * 17) % 97) as f64 / 96.0;
            if l.abs_diff(v) < 3 {
                1e4
            } else {
                10f64.powf(-4.0 + 8.0 * t)
            }
        })
        .collect();
    for m in SCHEMES {
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error).unwrap();
        let out = run(&op, &s);
        assert!(out.iter().all(|v| v.is_finite() && (0.0..=1e4).contains(v)), "{m}");
        for (k, &(l, v)) in pairs.iter().enumerate() {
            assert_eq!(out[l * n + v], s[k], "{m} keeps sample ({l},{v})");
        }
    }
}

#[test]
fn black_images_reconstruct_to_exact_zeros() {
    let n = 81;
    let pairs = lattice_with_border(n, 7);
    for m in SCHEMES {
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error).unwrap();
        assert!(run(&op, &vec![0.0; pairs.len()]).iter().all(|&v| v == 0.0), "{m}");
    }
}

#[test]
fn samples_clustered_on_the_specular_line_give_a_valid_operator() {
    // Only the border and a dense diagonal band: long thin triangles elsewhere.
    let n = 81;
    let mut pairs: Vec<(usize, usize)> = border_samples(n, n, 40).into_iter().map(|p| (p[0], p[1])).collect();
    for i in 1..n - 1 {
        pairs.push((i, i));
        pairs.push((i, n - 1 - i));
    }
    pairs.sort_unstable();
    pairs.dedup();
    let s: Vec<f64> = pairs.iter().map(|&(l, v)| if l == v { 5.0 } else { 0.1 }).collect();
    for m in SCHEMES {
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error).unwrap();
        let raw = run(
            &InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
                .unwrap()
                .with_clamp(ValueClamp::None),
            &s,
        );
        assert!(
            raw.iter().all(|v| v.is_finite() && v.abs() < 1e3),
            "{m}: unclamped values stay bounded"
        );
        assert!(run(&op, &s).iter().all(|v| (0.0..=5.0).contains(v)), "{m}");
    }
}

#[test]
fn a_plan_without_border_samples_is_refused_unless_nearest_is_asked() {
    let n = 21;
    let pairs: Vec<(usize, usize)> = (2..19)
        .step_by(4)
        .flat_map(|l| (2..19).step_by(4).map(move |v| (l, v)))
        .collect();
    for m in SCHEMES {
        let e = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Error)
            .err()
            .unwrap();
        assert!(e.to_string().contains("outside the convex hull"), "{m}: {e}");
        let op = InterpolationOperator::for_hu_grid(n, n, &pairs, m, OutsideHull::Nearest).unwrap();
        let s: Vec<f64> = (0..pairs.len()).map(|k| k as f64).collect();
        assert_eq!(run(&op, &s)[0], 0.0, "{m}: corner copies the nearest sample");
    }
}

#[test]
fn too_few_duplicate_and_collinear_samples_are_clear_errors() {
    for m in SCHEMES {
        let e = InterpolationOperator::for_hu_grid(9, 9, &[(0, 0), (8, 8)], m, OutsideHull::Error)
            .err()
            .unwrap();
        assert!(e.to_string().contains("at least 3"), "{e}");
        let e = InterpolationOperator::for_hu_grid(9, 9, &[(0, 0), (0, 8), (8, 0), (0, 8)], m, OutsideHull::Error)
            .err()
            .unwrap();
        assert!(e.to_string().contains("duplicate"), "{e}");
        let line: Vec<(usize, usize)> = (0..9).map(|i| (4, i)).collect();
        let e = InterpolationOperator::for_hu_grid(9, 9, &line, m, OutsideHull::Error)
            .err()
            .unwrap();
        assert!(e.to_string().contains("collinear"), "{e}");
    }
}
