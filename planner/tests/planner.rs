//! The slice planner on inputs with known answers.

use planner::sampling::slices::{SliceSet, STEPS};
use planner::{plan_from_slices, Layout, Method, PlannerConfig};

fn slices(diag: impl Fn(usize) -> f64, axial: impl Fn(usize) -> f64) -> SliceSet {
    let mut s = SliceSet {
        axial: [[0.0; STEPS]; 4],
        diagonal: [[0.0; STEPS]; 4],
    };
    for e in 0..4 {
        for k in 0..STEPS {
            s.axial[e][k] = axial(k);
            s.diagonal[e][k] = diag(k);
        }
        // The slices cross at k = 0 and 12: the same measurement.
        s.axial[e][0] = s.diagonal[e][0];
        s.axial[e][12] = s.diagonal[e][12];
    }
    s
}

fn peak(width: f64) -> impl Fn(usize) -> f64 {
    move |k| {
        let d = (k as f64).min(24.0 - k as f64);
        0.05 + 5.0 * (-(d * d) / (2.0 * width * width)).exp()
    }
}

fn configs() -> [PlannerConfig; 2] {
    [
        PlannerConfig::default(),
        PlannerConfig {
            method: Method::Paper,
            ..PlannerConfig::default()
        },
    ]
}

#[test]
fn constant_slices_give_a_small_valid_plan() {
    let flat = slices(|_| 0.3, |_| 0.3);
    for cfg in configs() {
        let (plan, report) = plan_from_slices(&flat, &Layout::ubo2003(), &cfg).unwrap();
        plan.validate().unwrap();
        assert!(plan.pairs.len() >= 40, "{}", plan.pairs.len());
        assert!(!plan.specular_preinterpolation, "no peak, no specular handling");
        if cfg.method == Method::Paper {
            // No extrema: even positions only, and the filter removes the redundant ones.
            assert!(report.after_filter < report.candidates, "{report:?}");
            assert!(plan.pairs.len() < 6561 / 8, "{}", plan.pairs.len());
        }
    }
}

#[test]
fn zero_slices_are_a_valid_plan_too() {
    let black = slices(|_| 0.0, |_| 0.0);
    for cfg in configs() {
        let (plan, _) = plan_from_slices(&black, &Layout::ubo2003(), &cfg).unwrap();
        plan.validate().unwrap();
    }
}

#[test]
fn a_narrow_peak_switches_specular_preinterpolation_on_and_a_wide_one_does_not() {
    let narrow = slices(peak(0.7), |_| 1.0);
    let (plan, report) = plan_from_slices(&narrow, &Layout::ubo2003(), &PlannerConfig::default()).unwrap();
    assert!(plan.specular_preinterpolation, "{:?}", report.ring_peaks);
    assert!(!plan.specular_rings.is_empty());
    let wide = slices(peak(5.0), |_| 1.0);
    let (plan, report) = plan_from_slices(&wide, &Layout::ubo2003(), &PlannerConfig::default()).unwrap();
    assert!(!plan.specular_preinterpolation, "{:?}", report.ring_peaks);
}

#[test]
fn hybrid_plans_hit_the_target_count_and_are_deterministic() {
    let s = slices(peak(1.5), |k| 1.0 + 0.2 * (k as f64 * 0.5).cos());
    let cfg = PlannerConfig {
        target_samples: Some(1200),
        ..PlannerConfig::default()
    };
    let (a, _) = plan_from_slices(&s, &Layout::ubo2003(), &cfg).unwrap();
    let (b, _) = plan_from_slices(&s, &Layout::ubo2003(), &cfg).unwrap();
    assert_eq!(a.pairs.len(), 1200);
    assert_eq!(a.to_json(), b.to_json(), "same input, same plan, byte for byte");
    // Without a target the count is the paper's, kept within 12–30 % of the pairs.
    let (c, _) = plan_from_slices(&s, &Layout::ubo2003(), &PlannerConfig::default()).unwrap();
    let share = c.pairs.len() as f64 / 6561.0;
    assert!((0.119..=0.301).contains(&share), "{share}");
}

#[test]
fn paper_refinement_never_increases_the_error_against_the_approximation() {
    let s = slices(peak(1.0), |k| 1.0 + 0.5 * (k as f64 * 0.26).sin().abs());
    let cfg = PlannerConfig {
        method: Method::Paper,
        ..PlannerConfig::default()
    };
    let (_, report) = plan_from_slices(&s, &Layout::ubo2003(), &cfg).unwrap();
    let (before, after, _) = report.refinement.unwrap();
    assert!(after <= before, "{before} → {after}");
    // --target-samples scales the thresholds towards the wanted count.
    let cfg = PlannerConfig {
        method: Method::Paper,
        target_samples: Some(1500),
        refine_m: 0,
        ..PlannerConfig::default()
    };
    let (plan, report) = plan_from_slices(&s, &Layout::ubo2003(), &cfg).unwrap();
    assert!(
        report.threshold_scale < 1.0 || plan.pairs.len() >= 1500 - 150,
        "{}",
        plan.pairs.len()
    );
}

#[test]
fn another_ring_layout_with_30_and_75_degree_rings_is_planned() {
    let layout = Layout::from_ring_spec("small", &[(0.0, 1), (30.0, 12), (50.0, 14), (75.0, 16)]).unwrap();
    let s = slices(peak(1.0), |_| 1.0);
    for cfg in configs() {
        let (plan, _) = plan_from_slices(&s, &layout, &cfg).unwrap();
        assert_eq!(plan.validate().unwrap(), layout);
        assert!(plan.pairs.iter().all(|p| p[0] < 43 && p[1] < 43));
    }
    let no75 = Layout::from_ring_spec("no75", &[(0.0, 1), (30.0, 12), (60.0, 16)]).unwrap();
    let e = plan_from_slices(&s, &no75, &PlannerConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("75"), "{e}");
}
