//! Issue 4's acceptance on the shared materials: the material-based
//! planner, planning for the scene it is judged in (SPEC §9's sphere
//! renders), beats a lattice of the same count on render PSNR — both the
//! plain lattice and a lattice over exactly the pairs the scene uses
//! (which knows the scene but not the material). Figures:
//! docs/results/2026-12-14-scene-planning.md.

mod common;

use btfeval::evaluate::reconstruct_from_truth;
use btfeval::reconstruct::ReconstructOptions;
use btfeval::simulate::plan_from_truth;
use btfeval::simulate::Reference;
use btfio::BtfArchive;
use btfio::{FullBtf, DEFAULT_MEMORY_LIMIT};
use planner::{Method, SamplingPlan};

fn render_psnr(truth: &FullBtf, reference: &Reference, plan: &SamplingPlan) -> f64 {
    let rec = reconstruct_from_truth(truth, plan, &ReconstructOptions::default()).unwrap();
    reference.score(&rec).unwrap().render_mean()["psnr"].as_f64().unwrap()
}

#[test]
fn the_scene_plan_beats_both_lattices_on_the_renders() {
    for name in ["leather-dark-32.ubo2003.zip", "weave-gold-32.ubo2003.zip"] {
        let truth = FullBtf::load(
            &BtfArchive::open(common::shared_file(name), None).unwrap(),
            DEFAULT_MEMORY_LIMIT,
        )
        .unwrap();
        let layout = &truth.layout;
        let n = layout.len();
        let scene = btfeval::scene::resolve("sphere", layout).unwrap().unwrap();
        let reference = Reference::new(&truth, true, 64).unwrap();
        let count = 656; // 10 % of the pairs
        let ours = plan_from_truth(
            &truth,
            Method::Hybrid,
            Some(count),
            planner::Interpolation::CUBIC,
            Some(&scene),
        )
        .unwrap();
        assert_eq!(ours.pairs.len(), count);
        assert_eq!(ours.parameters["scene"], "sphere");
        // A quarter of the budget stays a lattice over every pair, so the
        // configurations the scene does not use are still measured.
        let outside = ours.pairs.iter().filter(|&&p| !scene.uses(p)).count();
        assert!(outside >= count / 8, "{name}: {outside} pairs outside the scene");
        let lattice = SamplingPlan::uniform(layout, count);
        let scene_lattice = SamplingPlan::uniform_for_scene(layout, count, &scene);
        assert_eq!(scene_lattice.pairs.len(), count);
        assert!(scene_lattice
            .pairs
            .iter()
            .all(|&p| scene.uses(p) || scene_lattice.mandatory.contains(&p)));
        let (a, b, c) = (
            render_psnr(&truth, &reference, &ours),
            render_psnr(&truth, &reference, &scene_lattice),
            render_psnr(&truth, &reference, &lattice),
        );
        println!("{name}: scene plan {a:.2} dB, scene lattice {b:.2} dB, lattice {c:.2} dB ({n}² pairs)");
        assert!(
            a > b + 0.5,
            "{name}: the plan must beat the scene lattice: {a:.2} vs {b:.2} dB"
        );
        assert!(b > c, "{name}: {b:.2} vs {c:.2} dB");
    }
}

#[test]
fn the_paper_method_refuses_a_scene() {
    let truth = FullBtf::from_synth(
        &(btfeval::MaterialSpec {
            size: 8,
            ..Default::default()
        })
        .synthesise()
        .unwrap(),
    )
    .unwrap();
    let scene = btfeval::scene::resolve("sphere", &truth.layout).unwrap().unwrap();
    let e = plan_from_truth(&truth, Method::Paper, None, planner::Interpolation::CUBIC, Some(&scene)).unwrap_err();
    assert!(e.to_string().contains("hybrid"), "{e}");
}
