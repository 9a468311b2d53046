//! Helpers shared by the integration tests: where the shared data and the
//! Python reference environment are.
#![allow(dead_code)]

pub mod cluster;

use std::path::PathBuf;
use std::process::Command;

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared/data` beside the checkout (override with BTF_SHARED_DATA).
pub fn shared_data() -> PathBuf {
    std::env::var_os("BTF_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data"))
}

pub fn shared_file(name: &str) -> PathBuf {
    let p = shared_data().join(name);
    assert!(p.exists(), "test data {} is missing (set BTF_SHARED_DATA)", p.display());
    p
}

/// The Python with numpy/scipy/scikit-image: BTF_PYTHON, else the repo's
/// `.venv` (made by `./tests/run.sh`). Panics with instructions when absent, so
/// the reference checks cannot silently pass.
pub fn python() -> PathBuf {
    let p = std::env::var_os("BTF_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv/bin/python"));
    assert!(
        p.exists(),
        "reference Python {} not found: run ./tests/run.sh (it creates .venv with the reference packages) or set BTF_PYTHON",
        p.display()
    );
    p
}

/// Runs a reference script with arguments; returns its stdout, panicking
/// with its stderr on failure.
pub fn run_python(script: &str, args: &[&str]) -> String {
    let out = Command::new(python())
        .arg(repo_root().join("tests/reference").join(script))
        .args(args)
        .output()
        .expect("run reference python");
    assert!(
        out.status.success(),
        "{script} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// A deterministic uniform random stream in [0, 1).
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}
