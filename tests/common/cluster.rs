//! Helpers of the cluster tests (tests/cluster.rs, tests/chaos.rs).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use btfio::FullBtf;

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

/// `btf worker` as a process (one thread, errors-only logging).
pub fn spawn_worker(addr: &str, token_file: &Path, name: &str) -> Process {
    Process(
        Command::new(env!("CARGO_BIN_EXE_btf"))
            .args([
                "worker",
                "--coordinator",
                addr,
                "--threads",
                "1",
                "--name",
                name,
                "--token-file",
            ])
            .arg(token_file)
            .env("BTF_LOG", "error")
            .stdout(Stdio::null())
            .spawn()
            .expect("start a worker process"),
    )
}

/// `btf coordinator` as a process on loopback `port` (heartbeat timeout 2 s).
pub fn spawn_coordinator(port: u16, state: &Path, token_file: &Path) -> Process {
    Process(
        Command::new(env!("CARGO_BIN_EXE_btf"))
            .args([
                "coordinator",
                "--listen",
                &format!("127.0.0.1:{port}"),
                "--heartbeat-timeout-s",
                "2",
            ])
            .arg("--state")
            .arg(state)
            .arg("--token-file")
            .arg(token_file)
            .env("BTF_LOG", "error")
            .stdout(Stdio::null())
            .spawn()
            .expect("start the coordinator process"),
    )
}

/// A client of a coordinator that answers an authenticated request
/// (waiting up to 60 s for it to start).
pub async fn connect_retrying(addr: &str, token: &proto::ClusterToken) -> proto::CoordinatorClient {
    let t = Instant::now();
    loop {
        if let Ok(mut c) = proto::connect(addr, token, None).await {
            if c.list_jobs(proto::pb::ListJobsRequest {}).await.is_ok() {
                return c;
            }
        }
        assert!(t.elapsed() < Duration::from_secs(60), "coordinator {addr} unreachable");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
