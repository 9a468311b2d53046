//! Helpers of the cluster tests (tests/cluster.rs, tests/chaos.rs).

use std::path::{Path, PathBuf};
use std::process::{Child, Command};

use btf::full_btf::FullBtf;

/// A child process killed when dropped (a failing test leaks nothing).
pub struct Process(pub Child);

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Process {
    /// Sends a signal (`-STOP`, `-CONT`, `-TERM`) with `kill`.
    pub fn signal(&self, sig: &str) {
        let pid = self.0.id().to_string();
        assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
    }
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Writes `token` to `dir/token` (what `--token-file` reads).
pub fn token_file(dir: &Path, token: &str) -> PathBuf {
    let p = dir.join("token");
    std::fs::write(&p, format!("{token}\n")).unwrap();
    p
}

/// Two reconstructions hold the same values, bit for bit.
pub fn assert_bitwise_equal(a: &FullBtf, b: &FullBtf, what: &str) {
    assert_eq!(
        (a.width, a.height, a.data.len()),
        (b.width, b.height, b.data.len()),
        "{what}: sizes"
    );
    let differing = a
        .data
        .iter()
        .zip(&b.data)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(
        differing, 0,
        "{what}: {differing} values differ from the single-process reconstruction"
    );
}
