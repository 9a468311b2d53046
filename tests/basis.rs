//! The learned basis end to end through the CLI, on a shared material the
//! built-in basis never saw (it is learned from procedural materials only).

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn btf(cache: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_btf"))
        .args(args)
        .env("BTF_CACHE_DIR", cache)
        .output()
        .unwrap()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn unmeasured_rmse(text: &str) -> f64 {
    let i = text.find("(unmeasured pairs ").expect("an error line") + "(unmeasured pairs ".len();
    text[i..].split([' ', ')', ';']).next().unwrap().parse().unwrap()
}

/// Shared by the tests of this file, so the built-in basis is learned once.
fn cache() -> std::path::PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("btf-basis-cache")
}

#[test]
fn the_basis_beats_interpolation_of_the_same_sparse_plan_and_auto_takes_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::shared_file("glazed-tile-32.ubo2003.zip");
    let input = input.to_str().unwrap();
    let plan = dir.path().join("plan.json");
    let plan = plan.to_str().unwrap();
    ok(&btf(
        &cache(),
        &["plan", "--strategy", "basis", "--samples", "328", "-o", plan],
    ));
    let out = dir.path().join("rec");
    let out = out.to_str().unwrap();
    let run = |interp: &str| {
        ok(&btf(
            &cache(),
            &[
                "reconstruct",
                "-i",
                input,
                "-p",
                plan,
                "-o",
                out,
                "--interpolation",
                interp,
                "--reference",
                input,
            ],
        ))
    };
    let basis = run("basis");
    let linear = run("linear");
    let (b, l) = (unmeasured_rmse(&basis), unmeasured_rmse(&linear));
    // Measured 0.030 against 0.091 (docs/results/2026-12-16-basis.md).
    assert!(b < 0.5 * l, "basis {b} vs linear {l}:\n{basis}");
    assert!(basis.contains("basis builtin-v1 (rank "), "{basis}");
    let auto = run("auto");
    assert!(auto.starts_with("auto: basis"), "{auto}");
    assert!(unmeasured_rmse(&auto) < 0.5 * l, "{auto}");
    // With the slices and a prior share, the mirror neighbourhoods they
    // show are measured first: measured 0.020 against 0.030 without.
    let seeded = dir.path().join("seeded.json");
    let seeded = seeded.to_str().unwrap();
    ok(&btf(
        &cache(),
        &[
            "plan",
            "--strategy",
            "basis",
            "--input",
            input,
            "--samples",
            "328",
            "--basis-prior-share",
            "0.15",
            "-o",
            seeded,
        ],
    ));
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(seeded).unwrap()).unwrap();
    assert_eq!(plan["pairs"].as_array().unwrap().len(), 328);
    assert!(
        plan["parameters"]["priors"]["mirror"]["pairs"].as_u64().unwrap() > 0,
        "{}",
        plan["parameters"]
    );
    let with_slices = ok(&btf(
        &cache(),
        &[
            "reconstruct",
            "-i",
            input,
            "-p",
            seeded,
            "-o",
            out,
            "--interpolation",
            "basis",
            "--reference",
            input,
        ],
    ));
    assert!(unmeasured_rmse(&with_slices) < 0.8 * b, "{with_slices}");
}

#[test]
fn a_basis_is_learned_described_used_and_damage_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    ok(&btf(
        &cache(),
        &["synth", "--size", "8", "--seed", "5", "-o", &p("s.exr.zip")],
    ));
    ok(&btf(
        &cache(),
        &["synth", "--size", "8", "--material", "sharp", "-o", &p("t.exr.zip")],
    ));
    let text = ok(&btf(
        &cache(),
        &[
            "basis",
            "learn",
            "-i",
            &p("s.exr.zip"),
            &p("t.exr.zip"),
            "--k",
            "16",
            "-o",
            &p("b.btfbasis"),
        ],
    ));
    assert!(
        text.contains("learned 16 basis vectors over 6561 pairs from 384 rows"),
        "{text}"
    );
    let info: serde_json::Value =
        serde_json::from_str(ok(&btf(&cache(), &["basis", "info", &p("b.btfbasis"), "--json"])).trim()).unwrap();
    assert_eq!(info["k"], 16);
    assert_eq!(info["pairs"], 6561);
    assert_eq!(info["provenance"]["sources"].as_array().unwrap().len(), 2);
    // The learned basis reconstructs the material it was learned from at 5 %.
    ok(&btf(
        &cache(),
        &[
            "plan",
            "--strategy",
            "basis",
            "--basis",
            &p("b.btfbasis"),
            "--samples",
            "328",
            "-o",
            &p("plan.json"),
        ],
    ));
    let rec = ok(&btf(
        &cache(),
        &[
            "reconstruct",
            "-i",
            &p("s.exr.zip"),
            "-p",
            &p("plan.json"),
            "-o",
            &p("rec"),
            "--interpolation",
            "basis",
            "--basis",
            &p("b.btfbasis"),
            "--reference",
            &p("s.exr.zip"),
        ],
    ));
    assert!(rec.contains("basis b (rank "), "{rec}");
    // A damaged basis file is refused, naming the file and the damage.
    let bytes = std::fs::read(p("b.btfbasis")).unwrap();
    std::fs::write(p("cut.btfbasis"), &bytes[..bytes.len() - 8]).unwrap();
    let o = btf(
        &cache(),
        &[
            "reconstruct",
            "-i",
            &p("s.exr.zip"),
            "-p",
            &p("plan.json"),
            "-o",
            &p("rec2"),
            "--interpolation",
            "basis",
            "--basis",
            &p("cut.btfbasis"),
        ],
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cut.btfbasis") && err.contains("value bytes"), "{err}");
    // An out-of-range rank is refused by name.
    let o = btf(
        &cache(),
        &[
            "reconstruct",
            "-i",
            &p("s.exr.zip"),
            "-p",
            &p("plan.json"),
            "-o",
            &p("rec3"),
            "--interpolation",
            "basis",
            "--basis",
            &p("b.btfbasis"),
            "--basis-rank",
            "99",
        ],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--basis-rank 99"));
}

#[test]
fn the_cluster_reconstructs_with_the_basis_bit_for_bit_like_the_single_process() {
    use btfio::BtfArchive;
    use btfio::FullBtf;
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let input = common::shared_file("leather-dark-32.ubo2003.zip");
    let input = input.to_str().unwrap();
    ok(&btf(
        &cache(),
        &["plan", "--strategy", "basis", "--samples", "400", "-o", &p("plan.json")],
    ));
    let run = |out: &str, workers: &str| {
        ok(&btf(
            &cache(),
            &[
                "reconstruct",
                "-i",
                input,
                "-p",
                &p("plan.json"),
                "-o",
                out,
                "--interpolation",
                "basis+residual",
                "--tile",
                "16",
                "--workers",
                workers,
                "--no-estimate",
            ],
        ))
    };
    let single = run(&p("single"), "0");
    let cluster = run(&p("cluster"), "2");
    assert!(single.contains("basis builtin-v1 (rank "), "{single}");
    assert!(cluster.contains("reconstructed 4 tiles on 2 workers"), "{cluster}");
    let load = |d: &str| FullBtf::load(&BtfArchive::open(d, None).unwrap(), 1 << 34).unwrap();
    common::cluster::assert_bitwise_equal(&load(&p("single")), &load(&p("cluster")), "basis+residual");
}
