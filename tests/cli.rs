//! The `btf` command end to end: demo, synth → plan → reconstruct, and the
//! errors a user sees for bad plans and options.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use btfio::BtfArchive;
use planner::{Layout, SamplingPlan};

fn btf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_btf"))
        .args(args)
        .output()
        .expect("run btf")
}

fn ok(args: &[&str]) -> String {
    let o = btf(args);
    assert!(
        o.status.success(),
        "btf {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

fn fails(args: &[&str]) -> String {
    let o = btf(args);
    assert!(!o.status.success(), "btf {args:?} should fail");
    String::from_utf8(o.stderr).unwrap()
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn demo_runs_end_to_end_and_reports_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&["demo", "--size", "8", "--workdir", p(dir.path()), "--json"]);
    let last = out.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v["pairs"], 6561);
    let samples = v["samples"].as_u64().unwrap();
    assert!((1400..1600).contains(&samples), "{samples}");
    let psnr = v["error"]["psnr_db"].as_f64().unwrap();
    assert!(psnr.is_finite() && psnr > 10.0, "{v}");
    assert!(v["timing"]["pixels_per_s"].as_f64().unwrap() > 0.0);
    assert!(dir.path().join("reconstructed/layout.json").exists());
}

#[test]
fn a_plan_with_every_pair_reproduces_the_input_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    let plan = dir.path().join("plan.json");
    let out = dir.path().join("out");
    ok(&["synth", "--size", "5", "--seed", "3", "--output", p(&input)]);
    ok(&["plan", "--strategy", "all", "--output", p(&plan)]);
    for interp in ["cubic", "linear"] {
        ok(&[
            "reconstruct",
            "--input",
            p(&input),
            "--plan",
            p(&plan),
            "--output",
            p(&out),
            "--interpolation",
            interp,
        ]);
        let a = BtfArchive::open(&input, None).unwrap();
        let b = BtfArchive::open(&out, None).unwrap();
        for (l, v) in [(0, 0), (17, 44), (80, 80), (57, 3)] {
            assert_eq!(
                a.read_image(l, v).unwrap(),
                b.read_image(l, v).unwrap(),
                "{interp} ({l},{v})"
            );
        }
    }
}

#[test]
fn only_planned_images_are_needed_and_a_missing_one_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let layout = Layout::ubo2003();
    let small = SamplingPlan::uniform(&layout, 300);
    let big = SamplingPlan::uniform(&layout, 1500);
    let (small_path, big_path) = (dir.path().join("small.json"), dir.path().join("big.json"));
    std::fs::write(&small_path, small.to_json()).unwrap();
    std::fs::write(&big_path, big.to_json()).unwrap();
    // An archive holding exactly the small plan's images.
    let s = btfio::synth::SyntheticBtf::new(
        btfio::synth::SynthParams {
            size: 4,
            ..Default::default()
        },
        layout.clone(),
    );
    let sparse = dir.path().join("sparse.zip");
    {
        use std::io::Write;
        let mut z = zip::ZipWriter::new(std::fs::File::create(&sparse).unwrap());
        for &[l, v] in &small.pairs {
            let name = btfio::naming::pair_entry_name(&layout, l, v, "exr");
            z.start_file(name, zip::write::SimpleFileOptions::default()).unwrap();
            z.write_all(&btfio::codec::encode_exr_half(&s.image(l, v)).unwrap().0)
                .unwrap();
        }
        z.finish().unwrap();
    }
    let out = dir.path().join("out");
    ok(&["reconstruct", "-i", p(&sparse), "-p", p(&small_path), "-o", p(&out)]);
    let e = fails(&["reconstruct", "-i", p(&sparse), "-p", p(&big_path), "-o", p(&out)]);
    assert!(e.contains("missing image for pair (light"), "{e}");
    assert!(e.contains("expected entry \"tv"), "{e}");
}

#[test]
fn plans_without_border_samples_need_an_explicit_extrapolation() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "4", "--output", p(&input)]);
    let mut plan = SamplingPlan::uniform(&Layout::ubo2003(), 600);
    plan.pairs.retain(|p| p[0] > 0 && p[1] > 0);
    plan.mandatory.clear();
    let plan_path = dir.path().join("plan.json");
    std::fs::write(&plan_path, plan.to_json()).unwrap();
    let out = dir.path().join("out");
    let e = fails(&["reconstruct", "-i", p(&input), "-p", p(&plan_path), "-o", p(&out)]);
    assert!(e.contains("outside the convex hull"), "{e}");
    ok(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan_path),
        "-o",
        p(&out),
        "--outside",
        "nearest",
    ]);
}

#[test]
fn bad_options_and_plans_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "4", "--output", p(&input)]);
    let plan = dir.path().join("plan.json");
    ok(&["plan", "--strategy", "uniform", "--samples", "800", "-o", p(&plan)]);
    let out = dir.path().join("out");
    let e = fails(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan),
        "-o",
        p(&out),
        "--interpolation",
        "quintic",
    ]);
    assert!(
        e.contains("unknown interpolation \"quintic\"") && e.contains("cubic-global"),
        "{e}"
    );
    std::fs::write(&plan, r#"{"layout": "ubo2003", "pairs": [[0, 0], [0, 0], [1, 1]]}"#).unwrap();
    let e = fails(&["reconstruct", "-i", p(&input), "-p", p(&plan), "-o", p(&out)]);
    assert!(e.contains("[0, 0] is listed twice"), "{e}");
    std::fs::write(&plan, r#"{"layout": "ubo2003", "pairs": [[0, 0], [0, 80], [80, 0]"#).unwrap();
    let e = fails(&["reconstruct", "-i", p(&input), "-p", p(&plan), "-o", p(&out)]);
    assert!(e.contains("does not parse"), "{e}");
    std::fs::write(&plan, r#"{"layout": "ubo2003", "pairs": [[0, 0], [0, 1], [0, 2]]}"#).unwrap();
    let e = fails(&["reconstruct", "-i", p(&input), "-p", p(&plan), "-o", p(&out)]);
    assert!(e.contains("collinear"), "{e}");
    let e = fails(&[
        "reconstruct",
        "-i",
        p(&dir.path().join("nope.zip")),
        "-p",
        p(&plan),
        "-o",
        p(&out),
    ]);
    assert!(e.contains("nope.zip"), "{e}");
}

#[test]
fn info_describes_the_shared_archives() {
    let out = ok(&["info", "--json", p(&common::shared_file("leather-dark-32.ubo2003.zip"))]);
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["format"], "jpeg");
    assert_eq!(v["directions"], 81);
    assert_eq!(v["width"], 32);
    assert_eq!(v["images"], 6561);
}
