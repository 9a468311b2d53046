//! Plans from slices cut out of the shared materials, judged by per-pixel
//! RMSE between a lattice floor and a greedy ceiling (same count, same
//! interpolator). Figures: docs/results/2026-12-14-planner.md and
//! docs/results/2026-12-15-planner-priors.md.

mod common;

use btfeval::evaluate::plan_quality;
use btfio::slices::cut_slices;
use btfio::BtfArchive;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::{plan_from_slices, Interpolation, Method, PlannerConfig};

fn load(name: &str) -> FullBtf {
    FullBtf::load(
        &BtfArchive::open(common::shared_file(name), None).unwrap(),
        DEFAULT_MEMORY_LIMIT,
    )
    .unwrap()
}

fn plan(full: &FullBtf, method: Method) -> planner::SamplingPlan {
    let slices = cut_slices(full).unwrap();
    let cfg = PlannerConfig {
        method,
        ..PlannerConfig::default()
    };
    // As the CLI plans: the built-in basis where the one-shot plan uses it.
    let cfg = btfio::measured::planner_config(&cfg, &full.layout, &slices).unwrap();
    plan_from_slices(&slices, &full.layout, &cfg).unwrap().0
}

#[test]
fn leather_hybrid_plan_beats_the_lattice_and_reaches_half_the_ceiling() {
    let full = load("leather-dark-32.ubo2003.zip");
    let p = plan(&full, Method::Hybrid);
    let share = p.pairs.len() as f64 / 6561.0;
    assert!((0.12..=0.30).contains(&share), "{share}");
    for interp in [Interpolation::CUBIC, Interpolation::Linear] {
        let q = plan_quality(&full, &p, interp).unwrap();
        println!("{q:?}");
        assert!(q.plan_gain_db > 0.0, "{q:?}");
        assert!(q.share_of_ceiling >= 0.5, "{q:?}");
    }
    // The paper's own method also beats the lattice on this material.
    let q = plan_quality(&full, &plan(&full, Method::Paper), Interpolation::Linear).unwrap();
    assert!(q.plan_gain_db > 0.0, "{q:?}");
}

#[test]
fn weave_hybrid_plan_is_not_worse_than_the_lattice() {
    let full = load("weave-gold-32.ubo2003.zip");
    let p = plan(&full, Method::Hybrid);
    let share = p.pairs.len() as f64 / 6561.0;
    assert!((0.12..=0.30).contains(&share), "{share}");
    let lin = plan_quality(&full, &p, Interpolation::Linear).unwrap();
    println!("{lin:?}");
    assert!(lin.plan_gain_db > 0.0, "{lin:?}");
    // Measured +0.68 dB for cubic against a +0.85 dB ceiling (+0.58 with
    // the lattice at 0.5, +0.14 dB before the slice basis,
    // docs/results/2026-12-18-slice-basis.md, 2026-12-18-auto-default.md).
    let cub = plan_quality(&full, &p, Interpolation::CUBIC).unwrap();
    println!("{cub:?}");
    assert!(cub.plan_gain_db > 0.3, "{cub:?}");
    // The faithful paper method falls below the lattice with cubic, as SPEC §11 reports.
    let paper = plan_quality(&full, &plan(&full, Method::Paper), Interpolation::CUBIC).unwrap();
    assert!(
        paper.plan_rmse > cub.plan_rmse,
        "hybrid improves on the paper: {paper:?} vs {cub:?}"
    );
}

#[test]
fn one_shot_plan_places_the_weave_on_the_basis_fitted_to_its_slices() {
    // The weave's slices show too little contrast to trust their product
    // model, yet that model shows structure a lattice misses: a learned basis
    // fitted to the slices takes the greedy's share (docs/results/
    // 2026-12-18-slice-basis.md: 68 % of the ceiling at 1312 pairs, cubic,
    // against 13 % with the lattice taking the share; 63 % since the
    // lattice follows the basis's share, 2026-12-18-auto-default.md).
    let full = load("weave-gold-32.ubo2003.zip");
    let slices = cut_slices(&full).unwrap();
    let at = |low_contrast_model| {
        let cfg = PlannerConfig {
            target_samples: Some(1312),
            low_contrast_model,
            ..PlannerConfig::default()
        };
        let cfg = btfio::measured::planner_config(&cfg, &full.layout, &slices).unwrap();
        plan_from_slices(&slices, &full.layout, &cfg).unwrap().0
    };
    let p = at(planner::LowContrastModel::Basis);
    assert_eq!(p.pairs.len(), 1312);
    assert_eq!(p.parameters["greedy_on"], "slices+basis", "{}", p.parameters);
    assert_eq!(p.parameters["slice_basis"]["used"], true);
    let q = plan_quality(&full, &p, Interpolation::CUBIC).unwrap();
    println!("slice basis: {q:?}");
    assert!(q.share_of_ceiling >= 0.5, "{q:?}");
    // The variant as before: the lattice takes the share, and places worse.
    let old = at(planner::LowContrastModel::Lattice);
    assert_eq!(old.parameters["greedy_on"], "slices");
    assert!(old.parameters["slice_basis"].is_null());
    let q_old = plan_quality(&full, &old, Interpolation::CUBIC).unwrap();
    assert!(q_old.plan_rmse > q.plan_rmse, "{q_old:?} vs {q:?}");
}

/// The adaptive plan (the hybrid seed measured first, then rounds) at the
/// hybrid's count, both interpolations.
fn adaptive_quality(name: &str) -> Vec<btfeval::evaluate::PlanQuality> {
    let full = load(name);
    let slices = cut_slices(&full).unwrap();
    let a = btfeval::simulate::adaptive_from_truth(&slices, &full, &PlannerConfig::default()).unwrap();
    assert!(a.complete());
    [Interpolation::CUBIC, Interpolation::Linear]
        .into_iter()
        .map(|i| plan_quality(&full, &a.plan, i).unwrap())
        .collect()
}

#[test]
fn adaptive_plans_reach_half_the_ceiling_on_both_materials() {
    // Measured (docs/results/2026-12-14-adaptive-planning.md): weave 55 % / 53 %,
    // leather 79 % / 80 % (cubic / linear).
    for name in ["weave-gold-32.ubo2003.zip", "leather-dark-32.ubo2003.zip"] {
        for q in adaptive_quality(name) {
            println!("{name}: {q:?}");
            assert!(q.plan_gain_db > 0.0, "{name}: {q:?}");
            assert!(q.share_of_ceiling >= 0.5, "{name}: {q:?}");
        }
    }
}

#[test]
fn the_slice_basis_trims_the_adaptive_seeds_lattice_on_the_weave() {
    // The weave's slices do not trust the product model (contrast 0.45), but
    // the basis fitted to them predicts the slice directions it did not see
    // better than a lattice interpolates and takes 82 % of the one-shot
    // greedy's share at 1968 pairs: round 0's lattice moves from half of the
    // rest towards the trusted 0.35, and the basis rounds place the rest.
    // Measured 79 % → 89 % of the ceiling (docs/results/2026-12-18-lobe-extent.md).
    let full = load("weave-gold-32.ubo2003.zip");
    let slices = cut_slices(&full).unwrap();
    let run = |trusted: f64| {
        let cfg = PlannerConfig {
            target_samples: Some(1968),
            trusted_lattice_fraction: trusted,
            ..PlannerConfig::default()
        };
        let a = btfeval::simulate::adaptive_from_truth(&slices, &full, &cfg).unwrap();
        assert!(a.complete());
        let used = a.plan.parameters["lattice_fraction_used"].as_f64().unwrap();
        (used, plan_quality(&full, &a.plan, Interpolation::CUBIC).unwrap())
    };
    let (used, q) = run(0.35);
    assert!(used > 0.35 && used < 0.4, "{used}");
    // As before: a trusted fraction of 0.5 leaves round 0's lattice at half.
    let (old_used, old) = run(0.5);
    assert_eq!(old_used, 0.5);
    println!("now {q:?}\nbefore {old:?}");
    assert!(q.share_of_ceiling >= 0.85, "{q:?}");
    assert!(q.plan_rmse < old.plan_rmse, "{q:?} vs {old:?}");
}

#[test]
fn basis_rounds_find_the_weave_highlights_the_committee_misses() {
    // The weave's highlights run off both slice lines: the slices' models
    // miss them, and the committee's disagreement cannot see a peak no
    // sample touched. The learned basis refitted to the measured rounds
    // predicts them (docs/results/2026-12-17-basis-rounds.md: 96 % of the
    // ceiling at 1312 pairs, cubic, against 47 % with the committee).
    let full = load("weave-gold-32.ubo2003.zip");
    let slices = cut_slices(&full).unwrap();
    let cfg = PlannerConfig {
        target_samples: Some(1312),
        ..PlannerConfig::default()
    };
    let a = btfeval::simulate::adaptive_from_truth(&slices, &full, &cfg).unwrap();
    assert!(a.complete());
    assert_eq!(a.plan.pairs.len(), 1312);
    assert_eq!(a.plan.parameters["adaptive_model"], "basis");
    assert!(a.plan.parameters["adaptive_basis"]["name"]
        .as_str()
        .unwrap()
        .starts_with("builtin"));
    let q = plan_quality(&full, &a.plan, Interpolation::CUBIC).unwrap();
    println!("basis rounds: {q:?}");
    assert!(q.share_of_ceiling >= 0.7, "{q:?}");
}

#[test]
fn one_shot_weave_plans_reach_half_the_ceiling_under_the_default_reconstruction() {
    // The HDR weave's one-shot plan reached 38–47 % of the ceiling with
    // cubic-local, which overshoots between its clustered pairs; the default
    // reconstruction (`auto`) picks natural neighbour there from the planned
    // images, and with the slice basis taking the greedy's share the lattice
    // shrinks to the trusted fraction (measured 63 / 58 % at 920 / 1968
    // pairs, 87 % for weave-gold-32 at 1058; docs/results/2026-12-18-auto-default.md).
    for (name, counts) in [
        ("weave-gold-16.exr.zip", &[None, Some(1968)][..]),
        ("weave-gold-32.ubo2003.zip", &[None][..]),
    ] {
        let full = load(name);
        let slices = cut_slices(&full).unwrap();
        for &count in counts {
            let cfg = PlannerConfig {
                target_samples: count,
                ..PlannerConfig::default()
            };
            let cfg = btfio::measured::planner_config(&cfg, &full.layout, &slices).unwrap();
            let p = plan_from_slices(&slices, &full.layout, &cfg).unwrap().0;
            // The slice basis takes (nearly) all of the greedy's share, so
            // the lattice is (nearly) the trusted 0.35 (0.354 at 1968 pairs).
            let used = p.parameters["lattice_fraction_used"].as_f64().unwrap();
            assert!((0.35..0.4).contains(&(used + 1e-12)), "{name}: {}", p.parameters);
            let q = btfeval::evaluate::plan_quality_auto(&full, &p).unwrap();
            println!("{name}: {q:?}");
            assert!(q.ceiling_gain_db >= 1.0, "{name}: {q:?}");
            assert!(q.share_of_ceiling >= 0.5, "{name}: {q:?}");
        }
    }
}

#[test]
fn glazed_tile_priors_reach_half_the_ceiling_one_shot() {
    // A sharp isotropic highlight: the mirror prior sized from the slices
    // carries the plan (measured 78 % / 71 %, cubic / linear; before the
    // priors 18 % / 19 %).
    let full = load("glazed-tile-32.ubo2003.zip");
    let p = plan(&full, Method::Hybrid);
    let mirror = &p.parameters["mirror_prior"];
    assert!(mirror["pairs"].as_u64().unwrap() > 300, "{mirror}");
    for interp in [Interpolation::CUBIC, Interpolation::Linear] {
        let q = plan_quality(&full, &p, interp).unwrap();
        println!("{q:?}");
        assert!(q.share_of_ceiling >= 0.5, "{q:?}");
    }
}

#[test]
fn one_shot_plans_never_lose_to_the_lattice_on_synthetic_kinds() {
    // Sharp, broad, anisotropic and matte deep-relief materials that no
    // rule was fitted to one by one: the default plan is never more than
    // 0.2 dB below a lattice of its size (measured: +0.26 to +24.7 dB).
    for preset in [
        btfeval::SynthPreset::Sharp,
        btfeval::SynthPreset::Broad,
        btfeval::SynthPreset::Anisotropic,
        btfeval::SynthPreset::Diffuse,
    ] {
        let synth = (btfeval::MaterialSpec {
            size: 16,
            seed: 6,
            material: preset,
            ..Default::default()
        })
        .synthesise()
        .unwrap();
        let full = FullBtf::from_synth(&synth).unwrap();
        let p = plan(&full, Method::Hybrid);
        let q = plan_quality(&full, &p, Interpolation::CUBIC).unwrap();
        println!("{preset:?}: {q:?}");
        assert!(q.plan_gain_db > -0.2, "{preset:?}: {q:?}");
        if preset == btfeval::SynthPreset::Sharp {
            assert!(q.share_of_ceiling >= 0.5, "{preset:?}: {q:?}");
        }
        if preset == btfeval::SynthPreset::Anisotropic {
            // The slices' product model smears a brushed highlight (this
            // material: 46 % of the ceiling with `--greedy-model slices`, 85 %
            // with the default); the fitted lobe sees its anisotropy and the
            // greedy places on it.
            let fit = &p.parameters["lobe_fit"];
            let (ax, ay) = (fit["alpha_x"].as_f64().unwrap(), fit["alpha_y"].as_f64().unwrap());
            // Narrow along x, as the material is brushed (swapped axes place
            // worse than no lobe at all).
            assert!(ay / ax > 2.0 && fit["orientation_deg"] == 0.0, "{fit}");
            assert_eq!(p.parameters["greedy_on"], "slices+lobe", "{fit}");
            assert!(q.share_of_ceiling >= 0.5, "{preset:?}: {q:?}");
        }
    }
}

#[test]
fn deep_relief_shadows_are_no_highlight_for_the_one_shot_plan() {
    // The default material at relief 1.0 (not in the planner table): its
    // diagonal slice at (75°, 75°) swings with cast shadows, its maximum off
    // the mirror configuration, and its slices are not what the built-in
    // basis predicts well. Read as a highlight, that gave the product model
    // 63 % of the greedy's share and the basis 74 %, and the plan lost
    // 0.68 dB to the lattice at 1312 pairs. Now the greedy gets nothing, and
    // the lattice is laid the way the product model prefers: measured +0.03
    // dB (docs/results/2026-12-18-crossing-contrast.md), +0.25 dB since the
    // mirror prior reads the lobe's extent (2026-12-18-lobe-extent.md).
    let synth = (btfeval::MaterialSpec {
        size: 24,
        seed: 15,
        material: btfeval::SynthPreset::Default,
        relief: Some(1.0),
        ..Default::default()
    })
    .synthesise()
    .unwrap();
    let full = FullBtf::from_synth(&synth).unwrap();
    let slices = cut_slices(&full).unwrap();
    let plan_with = |lattice_choice: bool| {
        let cfg = PlannerConfig {
            target_samples: Some(1312),
            lattice_choice,
            ..PlannerConfig::default()
        };
        let cfg = btfio::measured::planner_config(&cfg, &full.layout, &slices).unwrap();
        plan_from_slices(&slices, &full.layout, &cfg).unwrap().0
    };
    let p = plan_with(true);
    assert_eq!(p.parameters["model_weight"], 0.0, "{}", p.parameters);
    let sb = &p.parameters["slice_basis"];
    assert_eq!(sb["used"], false, "{sb}");
    assert_eq!(sb["structure_weight"], 0.0, "{sb}");
    let ll = &p.parameters["lattice_layout"];
    let (far, reg) = (
        ll["product_error_farthest_point"].as_f64().unwrap(),
        ll["product_error_regular"].as_f64().unwrap(),
    );
    assert_eq!(
        ll["chosen"],
        if reg < far { "regular" } else { "farthest-point" },
        "{ll}"
    );
    let q = plan_quality(&full, &p, Interpolation::CUBIC).unwrap();
    println!("{q:?}");
    assert!(q.plan_gain_db > -0.2, "{q:?}");
    // Without the choice: farthest-point, as before, and nothing recorded.
    let fp = plan_with(false);
    assert!(fp.parameters["lattice_layout"].is_null(), "{}", fp.parameters);
    assert_eq!(fp.pairs == p.pairs, ll["chosen"] == "farthest-point", "{ll}");
    assert_eq!(fp.pairs.len(), p.pairs.len());
}
