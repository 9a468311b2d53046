//! Layouts beyond UBO2003: a synthetic archive with another ring set runs
//! through simulate (uniform, random, all), reconstruct (single process and
//! the embedded cluster, identical), and the slice planner refuses it with
//! a message saying why.

use std::process::Command;

fn btf(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_btf")).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = btf(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn a_45_direction_layout_runs_everywhere_but_the_slice_planner() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let archive = p("rings.exr.zip");
    ok(&[
        "synth",
        "--size",
        "12",
        "--rings",
        "0:1,20:8,45:16,70:20",
        "-o",
        &archive,
    ]);
    let info: serde_json::Value = serde_json::from_str(&ok(&["info", &archive, "--json"])).unwrap();
    assert_eq!(info["directions"], 45);
    assert_eq!(info["pairs"], 2025);
    for strategy in ["uniform", "random", "all"] {
        let out = ok(&[
            "simulate",
            "--input",
            &archive,
            "--strategy",
            strategy,
            "--samples",
            "300",
            "--render-size",
            "24",
            "--json",
        ]);
        let j: serde_json::Value = serde_json::from_str(out.trim().lines().last().unwrap()).unwrap();
        assert_eq!(j["pairs"], 2025, "{strategy}: {j}");
        if strategy == "all" {
            assert_eq!(j["render"]["mse"], 0.0);
        } else {
            assert!(j["render"]["psnr"].as_f64().unwrap() > 15.0, "{strategy}: {j}");
        }
    }
    // reconstruct: the plan names the layout; the cluster path agrees bit for bit.
    let plan = p("plan.json");
    let out = btf(&[
        "plan",
        "--input",
        &archive,
        "--strategy",
        "uniform",
        "--target-samples",
        "400",
        "-o",
        &plan,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for (out, extra) in [("single", &[][..]), ("cluster", &["--workers", "2"][..])] {
        let dest = p(out);
        let mut args = vec!["reconstruct", "-i", &archive, "-p", &plan, "-o", &dest, "--tile", "6"];
        args.extend_from_slice(extra);
        ok(&args);
    }
    let files = |d: &str| {
        let mut v: Vec<_> = walk(std::path::Path::new(d));
        v.sort();
        v
    };
    let (a, b) = (files(&p("single")), files(&p("cluster")));
    assert_eq!(a.len(), 2025 + 1, "2025 images and layout.json");
    assert_eq!(a.len(), b.len());
    for ((na, ba), (nb, bb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs");
    }
    // The slice planner needs rings at 30° and 75°: a clear refusal.
    let out = btf(&["plan", "--input", &archive, "-o", &p("hybrid.json")]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("30° and 75°") && err.contains("20°, 45°, 70°"), "{err}");
}

fn walk(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push((
                p.strip_prefix(dir).unwrap().display().to_string(),
                std::fs::read(&p).unwrap(),
            ));
        }
    }
    out
}
