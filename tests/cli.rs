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

/// A 4 px synthetic archive and an 800-pair lattice plan for it, in a
/// temporary folder.
fn small_input_and_lattice() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "4", "--output", p(&input)]);
    let plan = dir.path().join("plan.json");
    ok(&["plan", "--strategy", "uniform", "--samples", "800", "-o", p(&plan)]);
    (dir, input, plan)
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Every file under `root`, recursively: its path relative to `root` and
/// its bytes, sorted by path.
fn files_under(root: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let path = e.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let name = path.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.push((name, std::fs::read(&path).unwrap()));
            }
        }
    }
    let mut v = Vec::new();
    walk(root, root, &mut v);
    v.sort();
    v
}

#[test]
fn demo_runs_end_to_end_and_reports_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&["demo", "--size", "8", "--workdir", p(dir.path()), "--json"]);
    let last = out.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v["pairs"], 6561);
    let samples = v["samples"].as_u64().unwrap() as f64;
    assert!((0.12..=0.30).contains(&(samples / 6561.0)), "{samples}");
    assert!(
        v["gain_over_lattice_db"].as_f64().unwrap() > 0.0,
        "the plan beats a lattice of its size: {v}"
    );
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

/// `synth --only-plan` writes the archive a rig leaves: exactly the plan's
/// images, each the full render's, so the reconstruction from it is the
/// full archive's byte for byte; a plan of another layout is refused.
#[test]
fn synth_only_plan_writes_what_a_rig_measures() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.zip");
    ok(&["synth", "--size", "8", "-o", p(&full)]);
    let plan = dir.path().join("plan.json");
    ok(&["plan", "--input", p(&full), "-o", p(&plan)]);
    let part = dir.path().join("part");
    ok(&[
        "synth",
        "--size",
        "8",
        "--only-plan",
        p(&plan),
        "--form",
        "exr-folder",
        "-o",
        p(&part),
    ]);
    let planned = SamplingPlan::from_json(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let a = BtfArchive::open(&part, None).unwrap();
    assert_eq!(a.image_count(), planned.pairs.len());
    let (from_full, from_part) = (dir.path().join("a"), dir.path().join("b"));
    for (input, out) in [(&full, &from_full), (&part, &from_part)] {
        ok(&[
            "reconstruct",
            "-i",
            p(input),
            "-p",
            p(&plan),
            "-o",
            p(out),
            "--no-estimate",
        ]);
    }
    let (written, from_subset) = (files_under(&from_full), files_under(&from_part));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&written), names(&from_subset), "the same files");
    assert!(written.len() >= 6561, "{} files", written.len());
    for ((f, a), (_, b)) in written.iter().zip(&from_subset) {
        assert_eq!(a, b, "{f:?}");
    }
    let e = fails(&[
        "synth",
        "--size",
        "8",
        "--only-plan",
        p(&plan),
        "--form",
        "jpeg-zip",
        "-o",
        p(&dir.path().join("j.zip")),
    ]);
    assert!(e.contains("--exposure"), "{e}");
    let other = dir.path().join("other.zip");
    let e = fails(&[
        "synth",
        "--size",
        "8",
        "--rings",
        "0:1,30:6,75:6",
        "--only-plan",
        p(&plan),
        "-o",
        p(&other),
    ]);
    assert!(e.contains("plan.json"), "{e}");
    assert!(!other.exists());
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
    let (dir, input, plan) = small_input_and_lattice();
    let out = dir.path().join("out");
    let reconstruct_fails = |extra: &[&str]| {
        let mut args = vec!["reconstruct", "-i", p(&input), "-p", p(&plan), "-o", p(&out)];
        args.extend_from_slice(extra);
        fails(&args)
    };
    let e = reconstruct_fails(&["--interpolation", "quintic"]);
    // clap refuses it before anything is read, listing the choices.
    assert!(
        e.contains("invalid value 'quintic' for '--interpolation") && e.contains("cubic-global"),
        "{e}"
    );
    // An error whose source is in its message says it once.
    let e = fails(&["info", p(&dir.path().join("missing.zip"))]);
    assert_eq!(e.matches("No such file or directory").count(), 1, "{e}");
    // A reference of another size is refused before anything is written.
    let small = dir.path().join("small.zip");
    ok(&["synth", "--size", "2", "--output", p(&small)]);
    let e = reconstruct_fails(&["--reference", p(&small)]);
    assert!(e.contains("its images are 2×2 px, the input's 4×4 px"), "{e}");
    assert!(!out.exists(), "nothing written for a reference that cannot be compared");
    std::fs::write(&plan, r#"{"layout": "ubo2003", "pairs": [[0, 0], [0, 0], [1, 1]]}"#).unwrap();
    let e = reconstruct_fails(&[]);
    assert!(e.contains("[0, 0] is listed twice"), "{e}");
    std::fs::write(&plan, r#"{"layout": "ubo2003", "pairs": [[0, 0], [0, 80], [80, 0]"#).unwrap();
    let e = reconstruct_fails(&[]);
    assert!(e.contains("does not parse"), "{e}");
    std::fs::write(&plan, r#"{"layout": "ubo2003", "pairs": [[0, 0], [0, 1], [0, 2]]}"#).unwrap();
    let e = reconstruct_fails(&[]);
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

#[test]
fn plans_from_a_measured_slice_archive() {
    let dir = tempfile::tempdir().unwrap();
    let listed: serde_json::Value = serde_json::from_str(&ok(&["slice-directions", "--format", "json"])).unwrap();
    let listed = listed.as_array().unwrap();
    assert_eq!(listed.len(), 192);
    let params = btfio::synth::SynthParams {
        size: 6,
        ..Default::default()
    };
    let slices = dir.path().join("slices.zip");
    write_slice_archive(&slices, &params, None);
    let plan_path = dir.path().join("plan.json");
    let out = ok(&["plan", "--slices", p(&slices), "-o", p(&plan_path)]);
    assert!(out.contains("of 6561 pairs"), "{out}");
    let plan = SamplingPlan::from_json(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    let share = plan.pairs.len() as f64 / 6561.0;
    assert!((0.12..=0.30).contains(&share), "{share}");
    // The default synthetic material is one glossy lobe: the default greedy
    // places on the fitted lobe beside the product model, which
    // `--greedy-model slices` keeps to alone (a different plan of the same size).
    assert_eq!(plan.parameters["greedy_model"], "auto");
    assert_eq!(
        plan.parameters["greedy_on"], "slices+lobe",
        "{}",
        plan.parameters["lobe_fit"]
    );
    let before_path = dir.path().join("before.json");
    ok(&[
        "plan",
        "--slices",
        p(&slices),
        "--greedy-model",
        "slices",
        "-o",
        p(&before_path),
    ]);
    let before = SamplingPlan::from_json(&std::fs::read_to_string(&before_path).unwrap()).unwrap();
    assert_eq!(before.parameters["greedy_on"], "slices");
    assert_eq!(before.parameters["lobe_fit"], serde_json::Value::Null);
    assert_eq!(before.pairs.len(), plan.pairs.len());
    assert_ne!(before.pairs, plan.pairs);
    let out = ok(&[
        "-v",
        "plan",
        "--slices",
        p(&slices),
        "--greedy-model",
        "lobe",
        "-o",
        p(&before_path),
    ]);
    assert!(
        out.contains("lobe fitted to the slices: αx") && out.contains("greedy placed on: lobe"),
        "{out}"
    );
    let forced = SamplingPlan::from_json(&std::fs::read_to_string(&before_path).unwrap()).unwrap();
    assert_eq!(forced.parameters["greedy_on"], "lobe");
    let e = fails(&[
        "plan",
        "--slices",
        p(&slices),
        "--greedy-model",
        "best",
        "-o",
        p(&before_path),
    ]);
    assert!(e.contains("greedy-model"), "{e}");
    // The adaptive model: a bad name, and a basis for the committee (which uses none), are refused.
    let adaptive = [
        "plan",
        "--strategy",
        "adaptive",
        "--slices",
        p(&slices),
        "-o",
        p(&before_path),
    ];
    let e = fails(&[&adaptive[..], &["--adaptive-model", "oracle"]].concat());
    assert!(e.contains("adaptive-model"), "{e}");
    let e = fails(&[&adaptive[..], &["--adaptive-model", "committee", "--basis", p(&slices)]].concat());
    assert!(e.contains("--basis goes with --adaptive-model basis"), "{e}");
    // A missing slice image is named.
    let broken = dir.path().join("broken.zip");
    write_slice_archive(&broken, &params, Some("tl075 pl045 tv030 pv225"));
    let e = fails(&["plan", "--slices", p(&broken), "-o", p(&plan_path)]);
    assert!(
        e.contains("missing image") && e.contains("tl075 pl045 tv030 pv225"),
        "{e}"
    );
}

/// The slice archive of the synthetic material: one image per distinct
/// slice direction pair (axial and diagonal share their crossings), but `skip`.
fn write_slice_archive(path: &Path, params: &btfio::synth::SynthParams, skip: Option<&str>) {
    use std::io::Write;
    let listed: serde_json::Value = serde_json::from_str(&ok(&["slice-directions", "--format", "json"])).unwrap();
    let layout = btfio::slices::slice_layout();
    let s = btfio::synth::SyntheticBtf::new(params.clone(), layout.clone());
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let mut seen = std::collections::BTreeSet::new();
    for d in listed.as_array().unwrap() {
        let name = d["image_name"].as_str().unwrap().to_string();
        if !seen.insert(name.clone()) || Some(name.as_str()) == skip {
            continue;
        }
        let f = |k: &str| d[k].as_f64().unwrap();
        let l = layout.find(f("theta_i"), f("phi_i")).unwrap();
        let v = layout.find(f("theta_v"), f("phi_v")).unwrap();
        z.start_file(format!("{name}.exr"), zip::write::SimpleFileOptions::default())
            .unwrap();
        z.write_all(&btfio::codec::encode_exr_half(&s.image(l, v)).unwrap().0)
            .unwrap();
    }
    assert_eq!(seen.len(), 184, "axial and diagonal share their crossings");
    z.finish().unwrap();
}

/// A rig's archive of the images it measured (UBO naming, EXR); `bad` is
/// written as bytes that do not decode.
fn write_measured<'a>(
    path: &Path,
    material: &btfio::synth::SyntheticBtf,
    pairs: impl Iterator<Item = &'a [usize; 2]>,
    bad: Option<[usize; 2]>,
) {
    use std::io::Write;
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for q in pairs {
        z.start_file(
            btfio::naming::pair_entry_name(&material.layout, q[0], q[1], "exr"),
            zip::write::SimpleFileOptions::default(),
        )
        .unwrap();
        if Some(*q) == bad {
            z.write_all(b"not an exr").unwrap();
        } else {
            z.write_all(&btfio::codec::encode_exr_half(&material.image(q[0], q[1])).unwrap().0)
                .unwrap();
        }
    }
    z.finish().unwrap();
}

#[test]
fn an_adaptive_plan_is_measured_round_by_round_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let params = btfio::synth::SynthParams {
        size: 4,
        ..Default::default()
    };
    let slices = dir.path().join("slices.zip");
    write_slice_archive(&slices, &params, None);
    let layout = Layout::ubo2003();
    let material = btfio::synth::SyntheticBtf::new(params, layout.clone());
    let plan_path = dir.path().join("plan.json");
    let next = dir.path().join("next.csv");
    let measured = dir.path().join("measured.zip");
    let mut have: std::collections::BTreeSet<[usize; 2]> = Default::default();
    let mut rounds_seen = Vec::new();
    for round in 0.. {
        assert!(round < 10, "the plan never completes");
        let mut args = vec![
            "plan",
            "--strategy",
            "adaptive",
            "--adaptive-rounds",
            "2",
            "--slices",
            p(&slices),
            "-o",
            p(&plan_path),
            "--next-round",
            p(&next),
        ];
        if round > 0 {
            args.extend(["--measured", p(&measured)]);
        }
        let out = ok(&args);
        let plan = SamplingPlan::from_json(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
        let todo: Vec<[usize; 2]> = serde_json::from_value(plan.parameters["next_round"].clone()).unwrap();
        let csv = std::fs::read_to_string(&next).unwrap();
        assert_eq!(csv.lines().count(), todo.len() + 1, "{csv}");
        // Earlier rounds come back unchanged.
        let rounds: Vec<Vec<[usize; 2]>> = serde_json::from_value(plan.parameters["rounds"].clone()).unwrap();
        assert_eq!(rounds[..rounds_seen.len()], rounds_seen[..], "round {round}");
        rounds_seen = rounds.clone();
        if todo.is_empty() {
            assert_eq!(plan.parameters["complete"], true);
            assert_eq!(rounds.len(), 4, "seed, round 1, two rounds: {out}");
            assert!(have.iter().all(|q| plan.pairs.binary_search(q).is_ok()));
            assert_eq!(plan.pairs.len(), have.len());
            let share = plan.pairs.len() as f64 / 6561.0;
            assert!((0.12..=0.30).contains(&share), "{share}");
            break;
        }
        assert!(out.contains("incomplete: measure the"), "{out}");
        assert_eq!(plan.parameters["complete"], false);
        // The rig measures the round and adds it to its archive.
        have.extend(todo);
        write_measured(&measured, &material, have.iter(), None);
    }
    // A measured image that does not decode is named, and nothing is written over the
    // plan. The bad one is the last of round 0, so the archive opens (its first image
    // is read at opening) and the planner meets the bad one while measuring.
    let bad = *rounds_seen[0].iter().max().unwrap();
    let name = btfio::naming::pair_entry_name(&layout, bad[0], bad[1], "exr");
    write_measured(&measured, &material, rounds_seen[0].iter(), Some(bad));
    let before = std::fs::read_to_string(&plan_path).unwrap();
    let resume = [
        "plan",
        "--slices",
        p(&slices),
        "--measured",
        p(&measured),
        "-o",
        p(&plan_path),
    ];
    let e = fails(&[&resume[..], &["--strategy", "adaptive"]].concat());
    let stem = name.rsplit('/').next().unwrap().trim_end_matches(".exr");
    assert!(e.contains(stem), "{e}");
    assert_eq!(std::fs::read_to_string(&plan_path).unwrap(), before);
    // --measured belongs to the adaptive planner with slices.
    let e = fails(&resume);
    assert!(e.contains("--measured is for --strategy adaptive"), "{e}");
}

#[test]
fn reconstruct_applies_the_plans_specular_preinterpolation() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "4", "--output", p(&input)]);
    let plan_path = dir.path().join("plan.json");
    ok(&[
        "plan",
        "--input",
        p(&input),
        "-o",
        p(&plan_path),
        "--target-samples",
        "900",
    ]);
    let mut plan = SamplingPlan::from_json(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    // Measure only one specular pair in two of the 75° ring so that pre-interpolation has work.
    let line: Vec<[usize; 2]> = (0..24).map(|j| [57 + j, 57 + (j + 12) % 24]).collect();
    plan.pairs
        .retain(|pr| !line.contains(pr) || *pr == line[0] || *pr == line[12]);
    plan.specular_preinterpolation = true;
    plan.specular_rings = vec![5];
    std::fs::write(&plan_path, plan.to_json()).unwrap();
    let out = dir.path().join("out");
    ok(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan_path),
        "-o",
        p(&out),
        "--interpolation",
        "linear",
    ]);
    // Halfway between two measured specular pairs the value is their average (per pixel, per channel).
    let a = BtfArchive::open(&input, None).unwrap();
    let b = BtfArchive::open(&out, None).unwrap();
    let (x0, x12) = (a.read_image(57, 69).unwrap(), a.read_image(69, 57).unwrap());
    let got = b.read_image(63, 75).unwrap(); // line[6] = (57 + 6, 57 + 18)
    for i in 0..got.data.len() {
        let want = 0.5 * (x0.data[i] + x12.data[i]);
        assert!(
            (got.data[i] - want).abs() <= 2e-3 * want.abs() + 1e-6,
            "value {i}: {} vs {want}",
            got.data[i]
        );
    }
}

#[test]
fn sweep_reports_speed_against_error_with_plots() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("sweep");
    let out = ok(&[
        "sweep",
        "--size",
        "8",
        "--report",
        p(&report),
        "--strategies",
        "uniform,random",
        "--fractions",
        "10,20",
        "--interpolations",
        "linear",
        "--render-size",
        "16",
    ]);
    assert!(out.contains("sweep: 4 runs"), "{out}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap()).unwrap();
    let runs = json["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        assert!(r["pixels_per_s"].as_f64().unwrap() > 0.0);
        assert!(r["render_psnr"].as_f64().unwrap() > 10.0, "{r}");
        // Scene-free figures and the estimate beside them.
        let (whole, unmeasured, est) = (
            r["btf_rmse"].as_f64().unwrap(),
            r["btf_rmse_unmeasured"].as_f64().unwrap(),
            r["estimated_rmse"].as_f64().unwrap(),
        );
        assert!(
            whole > 0.0 && unmeasured >= whole && (0.3..3.0).contains(&(est / unmeasured)),
            "{r}"
        );
        let pct = r["samples"].as_f64().unwrap() / 6561.0 * 100.0;
        assert!((pct - r["fraction_pct"].as_f64().unwrap()).abs() < 1.0, "{r}");
    }
    // More samples, less error (same strategy and interpolation).
    assert!(runs[1]["render_psnr"].as_f64() > runs[0]["render_psnr"].as_f64());
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("| uniform | 20 |") && md.contains("Best strategy"), "{md}");
    // Figures need a TrueType font (present on the CI machines; elsewhere skipped with a warning).
    let figures: &[&str] = if btf::figures::font_available() {
        &[
            "psnr-vs-throughput",
            "de2000-vs-throughput",
            "psnr-vs-plan-time",
            "psnr-vs-samples",
            "btf-psnr-vs-samples",
        ]
    } else {
        eprintln!("no TrueType font: the figure checks are skipped");
        &[]
    };
    for &fig in figures {
        let s = std::fs::read_to_string(report.join(format!("{fig}.svg"))).unwrap();
        // The legend names strategies and interpolations; markers are polygons.
        assert!(
            s.starts_with("<svg") && s.contains("\nuniform\n") && s.contains("\nrandom\n") && s.contains("\nlinear\n"),
            "{fig}"
        );
        assert!(s.contains("<polygon"), "{fig}: markers");
        assert!(md.contains(&format!("({fig}.svg)")), "report.md links {fig}");
        // The PNG of the same figure: the first two strategies' colours are in it.
        let png = btfeval::metrics::Rgb8Image::read_png(&report.join(format!("{fig}.png"))).unwrap();
        assert_eq!((png.width, png.height), (1000, 600), "{fig}");
        for colour in [[0u8, 114, 178], [213, 94, 0]] {
            assert!(
                png.data.chunks_exact(3).any(|p| p == colour),
                "{fig}: colour {colour:?}"
            );
        }
    }
    assert!(fails(&["sweep", "--report", p(&report), "--strategies", "magic"]).contains("magic"));
}

#[test]
fn plan_for_a_scene_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let archive = dir.path().join("m.zip");
    ok(&["synth", "--size", "8", "-o", p(&archive)]);
    let plan = dir.path().join("plan.json");
    // A scene file: two configurations, one with a weight.
    let csv = dir.path().join("scene.csv");
    std::fs::write(
        &csv,
        "theta_i,phi_i,theta_v,phi_v,weight\n30,0,30,180\n45,90,15,270,2 # front\n",
    )
    .unwrap();
    for scene in ["sphere", p(&csv)] {
        let out = ok(&[
            "plan",
            "-i",
            p(&archive),
            "--scene",
            scene,
            "--target-samples",
            "700",
            "-o",
            p(&plan),
        ]);
        assert!(out.contains("700 of 6561"), "{out}");
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
        assert_eq!(json["parameters"]["scene"].as_str().unwrap(), scene);
        let sim = ok(&[
            "simulate",
            "-i",
            p(&archive),
            "--plan",
            p(&plan),
            "--render-size",
            "16",
            "--json",
        ]);
        assert!(sim.contains("\"render\""), "{sim}");
    }
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "30,0,30,180\n30,0,100,0\n").unwrap();
    let e = fails(&["plan", "-i", p(&archive), "--scene", p(&bad), "-o", p(&plan)]);
    assert!(e.contains("bad.csv, line 2") && e.contains("theta_v"), "{e}");
    let e = fails(&[
        "plan",
        "-i",
        p(&archive),
        "--scene",
        "sphere",
        "--strategy",
        "paper",
        "-o",
        p(&plan),
    ]);
    assert!(e.contains("--strategy hybrid"), "{e}");
    let e = fails(&[
        "simulate",
        "-i",
        p(&archive),
        "--strategy",
        "uniform-scene",
        "--scene",
        "none",
    ]);
    assert!(e.contains("needs a scene"), "{e}");
    let out = ok(&[
        "simulate",
        "-i",
        p(&archive),
        "--strategy",
        "uniform-scene",
        "--samples",
        "700",
        "--render-size",
        "16",
        "--json",
    ]);
    let last: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(last["strategy"], "uniform-scene");
    assert_eq!(last["samples"], 700);
}

/// `reconstruct` (single process and on the embedded cluster, which goes
/// through `export`) writes each form the readers read, chosen by the
/// output's name or `--form`; each is read back and agrees with the others.
#[test]
fn reconstruct_and_export_write_every_form_the_readers_read() {
    let (dir, input, plan) = small_input_and_lattice();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "reconstruct",
            "-i",
            p(&input),
            "-p",
            p(&plan),
            "-o",
            p(&out),
            "--no-estimate",
        ];
        args.extend_from_slice(extra);
        ok(&args);
        BtfArchive::open(&out, None).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let folder = run("rec", &[]);
    let zip = run("rec.zip", &[]);
    let cluster_zip = run("rec-cluster.zip", &["--workers", "1"]);
    let jpeg = run("rec-jpeg.zip", &["--form", "jpeg-zip", "--exposure", "2"]);
    assert!(dir.path().join("rec").is_dir() && dir.path().join("rec.zip").is_file());
    assert!(
        dir.path().join("rec-cluster.zip").is_file(),
        "export writes a zip for a .zip name"
    );
    assert_eq!(folder.format(), btfio::ImageFormat::Exr);
    assert_eq!(zip.format(), btfio::ImageFormat::Exr);
    assert_eq!(jpeg.format(), btfio::ImageFormat::Jpeg);
    let n = folder.layout().len();
    let (mut worst_jpeg, mut sum_jpeg, mut count) = (0f32, 0f64, 0usize);
    for (l, v) in [(0, 0), (3, 40), (n - 1, n / 2), (n / 3, n - 1)] {
        let a = folder.read_image(l, v).unwrap();
        assert_eq!(
            a.data,
            zip.read_image(l, v).unwrap().data,
            "pair ({l}, {v}): folder vs zip"
        );
        assert_eq!(
            a.data,
            cluster_zip.read_image(l, v).unwrap().data,
            "pair ({l}, {v}): cluster vs single process"
        );
        // The JPEG holds the values × 2, clipped and sRGB-encoded in 8 bits.
        for (x, y) in a.data.iter().zip(&jpeg.read_image(l, v).unwrap().data) {
            let d = ((x * 2.0).clamp(0.0, 1.0) - y).abs();
            worst_jpeg = worst_jpeg.max(d);
            sum_jpeg += d as f64;
            count += 1;
        }
    }
    // Lossy (quality 92, chroma subsampled, 4 px images): close on average,
    // a bounded worst case near white where sRGB steps are widest.
    let mean_jpeg = sum_jpeg / count as f64;
    assert!(
        mean_jpeg < 0.02 && worst_jpeg < 0.2,
        "JPEG round trip differs by {mean_jpeg} on average, {worst_jpeg} at worst"
    );
    let e = fails(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan),
        "-o",
        p(&dir.path().join("x.zip")),
        "--exposure",
        "2",
    ]);
    assert!(e.contains("--exposure is for --form jpeg-zip"), "{e}");
}

/// Plans a rig can act on: the JSON carries each pair's directions, the
/// CSV lists the pairs with angles and image names, `info --json` the
/// layout's directions; all agree with the layout.
#[test]
fn plans_and_info_give_the_directions_a_rig_drives() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("plan.json");
    let csv = dir.path().join("plan.csv");
    ok(&["plan", "--strategy", "uniform", "--samples", "300", "-o", p(&json)]);
    ok(&[
        "plan",
        "--strategy",
        "uniform",
        "--samples",
        "300",
        "-o",
        p(&csv),
        "--format",
        "csv",
    ]);
    let layout = Layout::ubo2003();
    let text = std::fs::read_to_string(&json).unwrap();
    let plan = SamplingPlan::from_json(&text).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let dirs = v["pair_directions"].as_array().unwrap();
    assert_eq!(dirs.len(), plan.pairs.len());
    let rows: Vec<String> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(
        rows[0],
        "index,light_index,view_index,theta_i,phi_i,theta_v,phi_v,image_name"
    );
    assert_eq!(rows.len(), plan.pairs.len() + 1);
    for (k, (&[l, w], row)) in plan.pairs.iter().zip(&rows[1..]).enumerate() {
        let c: Vec<&str> = row.split(',').collect();
        let (a, b) = (&layout.directions[l], &layout.directions[w]);
        assert_eq!(c[..3], [k.to_string(), l.to_string(), w.to_string()]);
        let angles: Vec<f64> = c[3..7].iter().map(|x| x.parse().unwrap()).collect();
        assert_eq!(angles, [a.theta_deg, a.phi_deg, b.theta_deg, b.phi_deg], "row {k}");
        assert_eq!(c[7], btfio::naming::pair_entry_name(&layout, l, w, "jpg"));
        assert_eq!(dirs[k]["theta_v"].as_f64().unwrap(), b.theta_deg);
        assert_eq!(dirs[k]["light_index"].as_u64().unwrap() as usize, l);
    }
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "2", "--output", p(&input)]);
    let info: serde_json::Value = serde_json::from_str(&ok(&["info", p(&input), "--json"])).unwrap();
    let list = info["direction_list"].as_array().unwrap();
    assert_eq!(list.len(), layout.len());
    assert_eq!(list[40]["phi"].as_f64().unwrap(), layout.directions[40].phi_deg);
}

/// `slice-archive` cuts what a rig would measure first out of a full
/// archive; planning from it gives the plan `plan --input` makes.
#[test]
fn a_slice_archive_cut_from_a_full_one_plans_like_the_full_one() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "4", "--material", "sharp", "--output", p(&input)]);
    let slices = dir.path().join("slices.zip");
    let out = ok(&["slice-archive", "--input", p(&input), "--output", p(&slices)]);
    assert!(out.contains("wrote 184 slice images"), "{out}");
    let (a, b) = (dir.path().join("a.json"), dir.path().join("b.json"));
    ok(&["plan", "--slices", p(&slices), "-o", p(&a)]);
    ok(&["plan", "--input", p(&input), "-o", p(&b)]);
    let read = |f: &Path| {
        SamplingPlan::from_json(&std::fs::read_to_string(f).unwrap())
            .unwrap()
            .pairs
    };
    assert_eq!(read(&a), read(&b));
    let e = fails(&[
        "slice-archive",
        "--input",
        p(&dir.path().join("none.zip")),
        "--output",
        p(&slices),
    ]);
    assert!(e.contains("none.zip"), "{e}");
}

#[test]
fn reconstruct_json_is_the_last_stdout_line_and_text_goes_to_stderr() {
    let (dir, input, plan) = small_input_and_lattice();
    for workers in ["0", "2"] {
        let out = dir.path().join(format!("out-{workers}"));
        let o = btf(&[
            "reconstruct",
            "-i",
            p(&input),
            "-p",
            p(&plan),
            "-o",
            p(&out),
            "--reference",
            p(&input),
            "--workers",
            workers,
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8(o.stdout).unwrap();
        assert_eq!(stdout.lines().count(), 1, "only the JSON on stdout: {stdout}");
        let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        // The default, auto: its choice, and every candidate's estimate
        // (the reported estimate is the choice's).
        let chosen = v["interpolation"].as_str().unwrap().to_string();
        let per = v["auto_estimates"].as_object().expect("auto's estimates");
        assert!(per.len() >= 3 && per.contains_key(&chosen), "{v}");
        assert_eq!(per[&chosen].as_f64(), v["estimated_rmse"].as_f64(), "{v}");
        assert_eq!(v["measured_pairs"], 800);
        assert_eq!(v["images"], 6561);
        assert_eq!(v["workers"], workers.parse::<u64>().unwrap());
        let est = v["estimated_rmse"].as_f64().expect("an estimate");
        let truth = v["error"]["rmse_unmeasured"].as_f64().unwrap();
        assert!(est > 0.0 && truth > 0.0);
        assert!((v["error"]["estimate_over_truth"].as_f64().unwrap() - est / truth).abs() < 1e-12);
        assert!(v["seconds"].is_object() && v["pixels_per_s"].as_f64().unwrap() > 0.0);
        let stderr = String::from_utf8(o.stderr).unwrap();
        assert!(stderr.contains("error against"), "{stderr}");
    }
}

/// Slices a rig measured on the UBO2003 directions (12 azimuths at 30°,
/// where the slice lines need 24): interpolated onto the slice lines in
/// azimuth, they plan exactly what `plan --input` of the full archive
/// plans (the full archive's slices are cut with the same weights); a
/// missing image is named with the slice direction it is for.
#[test]
fn slices_measured_on_another_layout_are_interpolated_onto_the_slice_lines() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let full = common::shared_file("glazed-tile-32.ubo2003.zip");
    let layout = Layout::ubo2003();
    let needed = planner::SliceSet::pairs_to_cut(&layout).unwrap();
    let copy = |out: &Path, skip: Option<(usize, usize)>| {
        let mut src = zip::ZipArchive::new(std::fs::File::open(&full).unwrap()).unwrap();
        let mut z = zip::ZipWriter::new(std::fs::File::create(out).unwrap());
        for &(l, v) in &needed {
            if Some((l, v)) == skip {
                continue;
            }
            let name = btfio::naming::pair_entry_name(&layout, l, v, "jpg");
            let mut bytes = Vec::new();
            src.by_name(&name).unwrap().read_to_end(&mut bytes).unwrap();
            z.start_file(name, zip::write::SimpleFileOptions::default()).unwrap();
            z.write_all(&bytes).unwrap();
        }
        z.finish().unwrap();
    };
    let slices = dir.path().join("rig-slices.zip");
    copy(&slices, None);
    let (a, b) = (dir.path().join("a.json"), dir.path().join("b.json"));
    let o = btf(&["plan", "--slices", p(&slices), "-o", p(&a)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("not measured and are interpolated in azimuth"),
        "{stderr}"
    );
    ok(&["plan", "--input", p(&full), "-o", p(&b)]);
    let read = |f: &Path| {
        SamplingPlan::from_json(&std::fs::read_to_string(f).unwrap())
            .unwrap()
            .pairs
    };
    assert_eq!(read(&a), read(&b));
    // One needed image left out: named, with the slice direction it serves.
    let gap = dir.path().join("gap.zip");
    // (pairs_to_cut also lists bracket pairs of weight 0; take one that counts.)
    let weights = planner::SliceSet::cut_weights(&layout).unwrap();
    let (l, v) = weights.iter().flatten().find(|(_, x)| *x > 0.0).unwrap().0;
    copy(&gap, Some((l, v)));
    let want = btfio::naming::pair_entry_name(&layout, l, v, "jpg");
    let want = want.rsplit('/').next().unwrap().trim_end_matches(".jpg");
    let e = fails(&["plan", "--slices", p(&gap), "-o", p(&a)]);
    assert!(
        e.contains("missing image") && e.contains(want) && e.contains("needed for slice direction"),
        "{e}"
    );
}

/// `--compression` sets every EXR the command writes: the same values, the
/// sizes in the documented order (none ≥ rle ≥ zip; on 4 px images RLE
/// gains nothing and the writer stores those blocks raw).
#[test]
fn one_compression_option_for_every_exr_writer() {
    let (dir, input, plan) = small_input_and_lattice();
    let mut sizes = Vec::new();
    let mut first: Option<BtfArchive> = None;
    for (c, workers) in [("zip", "0"), ("rle", "0"), ("none", "0"), ("none", "2")] {
        let out = dir.path().join(format!("out-{c}-{workers}.zip"));
        ok(&[
            "reconstruct",
            "-i",
            p(&input),
            "-p",
            p(&plan),
            "-o",
            p(&out),
            "--no-estimate",
            "--compression",
            c,
            "--workers",
            workers,
        ]);
        sizes.push(std::fs::metadata(&out).unwrap().len());
        let a = BtfArchive::open(&out, None).unwrap();
        if let Some(f) = &first {
            for (l, v) in [(0, 0), (40, 17), (80, 80)] {
                assert_eq!(
                    a.read_image(l, v).unwrap(),
                    f.read_image(l, v).unwrap(),
                    "{c}: pair ({l}, {v})"
                );
            }
        } else {
            first = Some(a);
        }
    }
    assert!(
        sizes[2] >= sizes[1] && sizes[1] >= sizes[0] && sizes[2] > sizes[0],
        "{sizes:?}"
    );
    assert_eq!(sizes[2], sizes[3], "--workers writes the same uncompressed archive");
    let e = fails(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan),
        "-o",
        p(&dir.path().join("x")),
        "--compression",
        "lz4",
    ]);
    assert!(e.contains("lz4") && e.contains("zip"), "{e}");
}

/// An output over half of `--max-memory-gib` streams through a file on
/// disk (single process and the cluster's export) and is the in-memory
/// output byte for byte, with the same error figures and the same JPEG
/// exposure.
#[test]
fn outputs_over_the_memory_budget_stream_through_disk_identically() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    ok(&["synth", "--size", "8", "--output", p(&input)]);
    let plan = dir.path().join("plan.json");
    ok(&["plan", "--input", p(&input), "-o", p(&plan)]);
    // 8² px × 6561 pairs × 12 B = 5 MB; 2 MB of budget streams it in 2 px tiles.
    let run = |name: &str, extra: &[&str]| -> serde_json::Value {
        let out = dir.path().join(name);
        let mut args = vec![
            "reconstruct",
            "-i",
            p(&input),
            "-p",
            p(&plan),
            "-o",
            p(&out),
            "--reference",
            p(&input),
            "--json",
        ];
        args.extend_from_slice(extra);
        let stdout = ok(&args);
        serde_json::from_str(stdout.lines().last().unwrap()).unwrap()
    };
    let small = ["--max-memory-gib", "0.002"];
    let memory = run("memory", &[]);
    let streamed = run("streamed", &small);
    assert_eq!(memory["streamed"], false);
    assert_eq!(streamed["streamed"], true);
    // --reference reads the values: the spill keeps them as computed.
    assert_eq!(streamed["spill_precision"], "f32");
    assert_eq!(memory["error"], streamed["error"], "the same error figures");
    let files = |name: &str| files_under(&dir.path().join(name));
    let (a, b) = (files("memory"), files("streamed"));
    assert_eq!(a.len(), 6562, "6561 images and layout.json");
    assert!(a == b, "streamed EXRs differ from the in-memory ones");
    // Without --reference, 4 MB of budget computes and writes the output a
    // band of views at a time from the planned samples in memory; --stream-via
    // file keeps the file. Both are the in-memory output.
    let budget = ["--max-memory-gib", "0.004"];
    for via in ["auto", "bands", "file"] {
        let out = dir.path().join(format!("via-{via}"));
        let stdout = ok(&[
            &["reconstruct", "-i", p(&input), "-p", p(&plan), "-o", p(&out), "--json"][..],
            &budget[..],
            &["--stream-via", via][..],
        ]
        .concat());
        let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
        assert_eq!(json["streamed"], true, "{via}");
        assert_eq!(
            json["stream_via"],
            if via == "file" { "file" } else { "bands" },
            "{via}"
        );
        if via == "file" {
            // Nothing but the EXR writer reads the values: halves.
            assert_eq!(json["spill_precision"], "half");
        }
        assert!(
            files(&format!("via-{via}")) == a,
            "--stream-via {via}: EXRs differ from the in-memory ones"
        );
    }
    // Bands that cannot hold the samples (0.6 MB) are refused when asked
    // for, not silently replaced.
    let e = fails(
        &[
            &[
                "reconstruct",
                "-i",
                p(&input),
                "-p",
                p(&plan),
                "-o",
                p(&dir.path().join("x")),
            ][..],
            &["--max-memory-gib", "0.0005", "--stream-via", "bands"][..],
        ]
        .concat(),
    );
    assert!(e.contains("--stream-via bands") && e.contains("do not fit"), "{e}");
    // The JPEG form's exposure comes from two passes over the spilled BTF.
    let jpeg = ["--form", "jpeg-zip"];
    run("memory-jpeg.zip", &jpeg);
    run("streamed-jpeg.zip", &[&jpeg[..], &small[..]].concat());
    // The cluster's export streams too.
    let cluster = run("cluster", &[&["--workers", "1"][..], &small[..]].concat());
    assert_eq!(cluster["streamed"], true);
    // (Its error figures are of the half-float output as written: not the same numbers.)
    let (mj, sj, c) = (
        BtfArchive::open(dir.path().join("memory-jpeg.zip"), None).unwrap(),
        BtfArchive::open(dir.path().join("streamed-jpeg.zip"), None).unwrap(),
        BtfArchive::open(dir.path().join("cluster"), None).unwrap(),
    );
    let folder = BtfArchive::open(dir.path().join("memory"), None).unwrap();
    let n = folder.layout().len();
    for l in 0..n {
        for v in 0..n {
            assert_eq!(
                mj.read_image(l, v).unwrap(),
                sj.read_image(l, v).unwrap(),
                "JPEG ({l}, {v})"
            );
            assert_eq!(
                folder.read_image(l, v).unwrap(),
                c.read_image(l, v).unwrap(),
                "cluster ({l}, {v})"
            );
        }
    }
}

/// A UBO2014-sized layout (151 directions, 22801 pairs) through plan,
/// the streamed single process, the cluster and its export, at 16 px
/// (the 64² and larger runs are in docs/results/2026-12-16-bounded-memory.md).
#[test]
fn a_151_direction_layout_runs_through_plan_reconstruct_and_the_cluster() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.zip");
    let rings = "0:1,15:10,30:20,45:30,60:40,75:50";
    ok(&["synth", "--size", "16", "--rings", rings, "--output", p(&input)]);
    let plan_path = dir.path().join("plan.json");
    ok(&["plan", "--input", p(&input), "-o", p(&plan_path)]);
    let plan = SamplingPlan::from_json(&std::fs::read_to_string(&plan_path).unwrap()).unwrap();
    let archive = BtfArchive::open(&input, None).unwrap();
    assert_eq!(archive.layout().len(), 151);
    let pairs = plan.pairs_for(archive.layout()).unwrap();
    assert!(
        (0.10..=0.30).contains(&(pairs.len() as f64 / 22801.0)),
        "{} pairs",
        pairs.len()
    );
    let single = dir.path().join("single");
    let json = ok(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan_path),
        "-o",
        p(&single),
        "--no-estimate",
        "--max-memory-gib",
        "0.01",
        "--json",
    ]);
    let json: serde_json::Value = serde_json::from_str(json.lines().last().unwrap()).unwrap();
    assert_eq!(
        (json["streamed"].as_bool(), json["images"].as_u64()),
        (Some(true), Some(22801))
    );
    let cluster = dir.path().join("cluster");
    ok(&[
        "reconstruct",
        "-i",
        p(&input),
        "-p",
        p(&plan_path),
        "-o",
        p(&cluster),
        "--no-estimate",
        "--workers",
        "2",
        "--tile",
        "8",
    ]);
    let (a, b) = (
        BtfArchive::open(&single, None).unwrap(),
        BtfArchive::open(&cluster, None).unwrap(),
    );
    for (l, v) in [(0, 0), (10, 140), (150, 75), (77, 3)] {
        assert_eq!(
            a.read_image(l, v).unwrap(),
            b.read_image(l, v).unwrap(),
            "pair ({l}, {v})"
        );
    }
    // The measured pairs come through exactly (as half floats).
    let (l, v) = pairs[pairs.len() / 2];
    let measured = archive.read_image(l, v).unwrap();
    let mut expected = measured.data.clone();
    btfio::codec::round_to_half(&mut expected);
    assert_eq!(a.read_image(l, v).unwrap().data, expected);
}

#[test]
fn bench_end_to_end_times_every_step_with_its_own_peak_rss() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&[
        "bench",
        "--end-to-end",
        "--size",
        "16",
        "--compressions",
        "none,rle",
        "--workdir",
        p(dir.path()),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let steps = v["steps"].as_array().unwrap();
    // synth, plan, then per compression: one process, workers, export, disk.
    assert_eq!(steps.len(), 2 + 2 * 4, "{out}");
    for s in steps {
        assert!(s["seconds"].as_f64().unwrap() > 0.0, "{s}");
        assert!(s["bytes_written"].as_u64().unwrap() > 0, "{s}");
        let name = s["step"].as_str().unwrap();
        if !name.starts_with("disk write") {
            // Each step reports its own peak (a few MiB at least).
            let rss = s["peak_rss_bytes"].as_u64().unwrap_or(0);
            assert!(rss > (2 << 20), "{name}: {rss}");
        }
        if name.starts_with("reconstruct") || name.starts_with("export") {
            assert!(s["times_disk_write"].as_f64().unwrap() > 0.0, "{s}");
            assert!(s["pixels_per_s"].as_f64().unwrap() > 0.0, "{s}");
        }
    }
    for i in v["identical"].as_array().unwrap() {
        assert_eq!(i["identical"], true, "{i}");
    }
    // The outputs are removed once compared (no --keep); the plan and input stay.
    assert!(dir.path().join("plan.json").is_file());
    assert!(!dir.path().join("single-none.zip").exists());
}
