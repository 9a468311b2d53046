//! Faults a real cluster meets (issue 17), each reproduced on loopback:
//! for every one the final export is byte-identical to a single-process
//! reconstruction, or the job fails (or is refused) with a message naming
//! the cause, and nothing the user had is gone. The table of scenarios and
//! outcomes is in docs/results/2026-12-16-chaos.md.

mod common;

use common::cluster::{free_port, spawn_coordinator, spawn_worker};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use btfeval::reconstruct::{reconstruct_archive, ReconstructOptions};
use btfio::FullBtf;
use btfio::{write_btf, ArchiveForm, BtfArchive};
use btfstore::{keys, JobManifest, StoreLocation};
use coordinator::{CoordinatorConfig, CoordinatorHandle};
use planner::SamplingPlan;
use proto::pb::{self, JobState};
use proto::ClusterToken;
use tonic::Code;

const TILE: usize = 8;
const TOKEN: &str = "chaos-test-token-0123456789abcdef";

fn input() -> PathBuf {
    common::shared_file("leather-dark-32.ubo2003.zip")
}

fn plan() -> SamplingPlan {
    SamplingPlan::uniform(&planner::Layout::ubo2003(), 900)
}

fn token() -> ClusterToken {
    ClusterToken::new(TOKEN, "test").unwrap()
}

/// The single-process reconstruction (EXR round trip: the cluster's output
/// is half-float), computed once per test binary.
fn reference() -> &'static FullBtf {
    static REF: OnceLock<FullBtf> = OnceLock::new();
    REF.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let archive = BtfArchive::open(input(), None).unwrap();
        let opts = ReconstructOptions {
            tile: TILE,
            ..ReconstructOptions::default()
        };
        let (out, _) = reconstruct_archive(&archive, &plan(), &opts, &indicatif::ProgressBar::hidden()).unwrap();
        let path = dir.path().join("single");
        write_btf(&path, &out.layout, ArchiveForm::ExrFolder, |l, v| Ok(out.image(l, v))).unwrap();
        FullBtf::load(&BtfArchive::open(&path, None).unwrap(), 1 << 34).unwrap()
    })
}

fn assert_matches_reference(b: &FullBtf, what: &str) {
    common::cluster::assert_bitwise_equal(reference(), b, what);
}

async fn export(store: &str, dir: &Path, name: &str) -> anyhow::Result<FullBtf> {
    let out = dir.join(name);
    btf::cluster::export_job(
        &StoreLocation::open(store)?,
        &out,
        ArchiveForm::ExrFolder,
        btfio::codec::ExrCompression::Zip,
        1 << 34,
    )
    .await?;
    Ok(FullBtf::load(&BtfArchive::open(&out, None)?, 1 << 34)?)
}

fn request(output: &str) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        input: input().display().to_string(),
        plan_json: plan().to_json(),
        output: output.into(),
        tile_size: TILE as u32,
        ..Default::default()
    }
}

fn fast(state: Option<&Path>) -> CoordinatorConfig {
    CoordinatorConfig {
        state: state.map(|p| StoreLocation::open(p.to_str().unwrap()).unwrap()),
        heartbeat_interval: Duration::from_millis(300),
        heartbeat_timeout: Duration::from_secs(2),
        lease_timeout: Duration::from_secs(10),
        retry_backoff: Duration::from_millis(50),
        max_retry_backoff: Duration::from_millis(500),
        tick: Duration::from_millis(100),
        store_outage_budget: Duration::from_secs(60),
        ..CoordinatorConfig::default()
    }
}

/// An in-process coordinator that can be stopped (and another started on
/// the same port and state).
struct Coord {
    handle: CoordinatorHandle,
    stop: tokio::sync::oneshot::Sender<()>,
}

impl Coord {
    async fn start(cfg: CoordinatorConfig, port: u16) -> anyhow::Result<Self> {
        Self::start_with(cfg, port, proto::TokenCheck::new(token())).await
    }

    async fn start_with(cfg: CoordinatorConfig, port: u16, check: proto::TokenCheck) -> anyhow::Result<Self> {
        let listener = tokio::net::TcpListener::bind(("127.0.0.1", port)).await?;
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let handle = coordinator::serve(cfg, listener, check, None, async move {
            let _ = rx.await;
        })
        .await?;
        Ok(Self { handle, stop })
    }

    fn addr(&self) -> String {
        self.handle.addr.to_string()
    }

    async fn client(&self) -> proto::CoordinatorClient {
        proto::connect(&self.addr(), &token(), None).await.unwrap()
    }

    async fn stop(self) {
        let _ = self.stop.send(());
        let _ = self.handle.join().await;
    }
}

/// An in-process worker, stopped gracefully when dropped via `stop`.
struct Worker {
    task: tokio::task::JoinHandle<anyhow::Result<worker::WorkerStats>>,
    stop: tokio::sync::oneshot::Sender<()>,
}

impl Worker {
    fn start(addr: &str, name: &str) -> Self {
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(worker::run(
            worker::WorkerConfig {
                coordinator: addr.into(),
                token: token(),
                tls: None,
                threads: 1,
                name: name.into(),
                stores: worker::execute::StorePolicy {
                    allowed: Vec::new(),
                    outage_budget: Duration::from_secs(30),
                },
            },
            async move {
                let _ = rx.await;
            },
        ));
        Self { task, stop }
    }

    async fn stop(self) {
        let _ = self.stop.send(());
        let _ = self.task.await;
    }
}

async fn status(c: &mut proto::CoordinatorClient, id: &str) -> pb::JobStatusResponse {
    c.job_status(pb::JobStatusRequest { job_id: id.into() })
        .await
        .unwrap()
        .into_inner()
}

fn state_of(s: &pb::JobStatusResponse) -> JobState {
    JobState::try_from(s.state).unwrap()
}

fn ended(s: &pb::JobStatusResponse) -> bool {
    matches!(
        state_of(s),
        JobState::Succeeded | JobState::Failed | JobState::Cancelled
    )
}

/// Polls until `pred` holds or the job ends; returns the last status.
async fn wait_until(
    c: &mut proto::CoordinatorClient,
    id: &str,
    pred: impl Fn(&pb::JobStatusResponse) -> bool,
) -> pb::JobStatusResponse {
    let t = Instant::now();
    loop {
        let s = status(c, id).await;
        if pred(&s) || ended(&s) {
            return s;
        }
        assert!(t.elapsed() < Duration::from_secs(240), "job {id} stuck: {s:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn submit(c: &mut proto::CoordinatorClient, req: pb::SubmitJobRequest) -> Result<String, tonic::Status> {
    c.submit_job(req).await.map(|r| r.into_inner().job_id)
}

/// Runs the standard job to `store` with one in-process worker to success.
async fn run_to_success(coord: &Coord, store: &str, job_id: &str) -> pb::JobStatusResponse {
    let mut c = coord.client().await;
    let w = Worker::start(&coord.addr(), "w");
    let id = submit(
        &mut c,
        pb::SubmitJobRequest {
            job_id: job_id.into(),
            ..request(store)
        },
    )
    .await
    .unwrap();
    let s = wait_until(&mut c, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    // The error estimated at ingest is in the status and the manifest.
    assert!(s.estimated_rmse > 0.0 && s.estimated_rmse < 1.0, "{s:?}");
    assert_eq!(manifest(store).estimated_rmse, Some(s.estimated_rmse));
    s
}

fn manifest(store: &str) -> JobManifest {
    let bytes = std::fs::read(Path::new(store).join(keys::MANIFEST)).unwrap();
    JobManifest::from_json(&bytes, keys::MANIFEST).unwrap()
}

/// A hand-driven worker: registers, leases, and then does whatever a test
/// needs (stall, lie, write late).
struct FakeWorker {
    client: proto::CoordinatorClient,
    id: String,
}

impl FakeWorker {
    async fn register(addr: &str, max_leases: u32) -> Self {
        let mut client = proto::connect(addr, &token(), None).await.unwrap();
        let id = client
            .register_worker(pb::RegisterWorkerRequest {
                name: "fake".into(),
                threads: 1,
                max_leases,
                version: "test".into(),
                protocol: proto::PROTOCOL_VERSION,
            })
            .await
            .unwrap()
            .into_inner()
            .worker_id;
        Self { client, id }
    }

    async fn lease(&mut self) -> Option<pb::TileTask> {
        self.client
            .lease_tile(pb::LeaseTileRequest {
                worker_id: self.id.clone(),
            })
            .await
            .unwrap()
            .into_inner()
            .task
    }

    /// A lease, waiting for the job to be running.
    async fn lease_wait(&mut self) -> pb::TileTask {
        let t = Instant::now();
        loop {
            if let Some(task) = self.lease().await {
                return task;
            }
            assert!(t.elapsed() < Duration::from_secs(60), "no tile to lease");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    async fn heartbeat(&mut self, leases: Vec<String>) -> pb::HeartbeatResponse {
        self.client
            .heartbeat(pb::HeartbeatRequest {
                worker_id: self.id.clone(),
                lease_ids: leases,
            })
            .await
            .unwrap()
            .into_inner()
    }

    async fn report_done(&mut self, task: &pb::TileTask, sha: &str, bytes: u64) -> Result<bool, tonic::Status> {
        self.client
            .report_tile(pb::ReportTileRequest {
                worker_id: self.id.clone(),
                lease_id: task.lease_id.clone(),
                outcome: Some(pb::report_tile_request::Outcome::Done(pb::TileDone {
                    output_key: task.output_key.clone(),
                    output_blake3: sha.into(),
                    output_bytes: bytes,
                    timings: None,
                    clamped_values: 0,
                })),
            })
            .await
            .map(|r| r.into_inner().accepted)
    }
}

fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for e in walk(dir) {
        out.push((e.clone(), std::fs::read(&e).unwrap()));
    }
    out.sort();
    out
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

// ---------------------------------------------------------------------------
// Data or work lost before issue 17.
// ---------------------------------------------------------------------------

/// Scenario 1: a second job with a typo in its input, or without
/// --overwrite, or with a plan that does not fit, submitted to a finished
/// job's output, changes nothing there; an explicit overwrite replaces it
/// and removes only the replaced job's objects.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failing_resubmit_leaves_the_finished_job_exportable() {
    let dir = tempfile::tempdir().unwrap();
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let store = dir.path().join("out").display().to_string();
    run_to_success(&coord, &store, "first").await;
    let before = snapshot(Path::new(&store));
    let mut c = coord.client().await;

    let typo = pb::SubmitJobRequest {
        job_id: "second".into(),
        input: format!("{}.typo", input().display()),
        overwrite: true,
        ..request(&store)
    };
    let e = submit(&mut c, typo).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
    assert!(
        e.message().contains(".typo") && e.message().contains("does not exist"),
        "{}",
        e.message()
    );

    let no_overwrite = pb::SubmitJobRequest {
        job_id: "second".into(),
        ..request(&store)
    };
    let e = submit(&mut c, no_overwrite).await.unwrap_err();
    assert!(
        e.message().contains("holds job first") && e.message().contains("--overwrite"),
        "{}",
        e.message()
    );

    // A plan for another layout passes the submit and fails the ingest,
    // before anything is written.
    let bad_plan = pb::SubmitJobRequest {
        job_id: "third".into(),
        plan_json: SamplingPlan::uniform(
            &planner::Layout::from_ring_spec("small", &[(0.0, 1), (45.0, 6)]).unwrap(),
            50,
        )
        .to_json(),
        overwrite: true,
        ..request(&store)
    };
    let id = submit(&mut c, bad_plan).await.unwrap();
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Failed, "{s:?}");
    assert_eq!(
        snapshot(Path::new(&store)),
        before,
        "a refused or failed job changed the output"
    );
    assert_matches_reference(
        &export(&store, dir.path(), "a").await.unwrap(),
        "the first job after refusals",
    );

    // An explicit overwrite replaces the job; the first job's run folder goes.
    run_to_success_overwrite(&coord, &store, "fourth").await;
    assert_eq!(manifest(&store).job_id, "fourth");
    let first_run = Path::new(&store).join(keys::run_prefix("first"));
    assert!(
        !first_run.exists() || walk(&first_run).is_empty(),
        "the replaced job's objects are left"
    );
    assert_matches_reference(&export(&store, dir.path(), "b").await.unwrap(), "the replacing job");
    coord.stop().await;
}

/// Scenario 2: an output holding the user's files is refused without
/// --overwrite; with it the job runs beside them and they are untouched.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_output_holding_user_files_is_refused_and_never_emptied() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("lab");
    std::fs::create_dir_all(store.join("done")).unwrap();
    std::fs::write(store.join("notes.txt"), b"measurement log").unwrap();
    std::fs::write(store.join("done/calibration.txt"), b"do not delete").unwrap();
    let before = snapshot(&store);
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let mut c = coord.client().await;
    let e = submit(&mut c, request(store.to_str().unwrap())).await.unwrap_err();
    assert!(
        e.message().contains("this tool did not write") && e.message().contains("notes.txt"),
        "{}",
        e.message()
    );
    assert_eq!(snapshot(&store), before);
    let w = Worker::start(&coord.addr(), "w");
    let id = submit(
        &mut c,
        pb::SubmitJobRequest {
            overwrite: true,
            ..request(store.to_str().unwrap())
        },
    )
    .await
    .unwrap();
    let s = wait_until(&mut c, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    for (path, bytes) in &before {
        assert_eq!(&std::fs::read(path).unwrap(), bytes, "{} changed", path.display());
    }
    assert_matches_reference(
        &export(store.to_str().unwrap(), dir.path(), "x").await.unwrap(),
        "beside user files",
    );
    coord.stop().await;
}

/// Scenario 3: a worker that held a lease of a cancelled job writes its
/// tile late, after a new job on the same output committed that tile: its
/// key is its own lease's, never the committed object, and its report is
/// refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stale_worker_cannot_overwrite_a_committed_tile() {
    let dir = tempfile::tempdir().unwrap();
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let store = dir.path().join("out").display().to_string();
    let mut c = coord.client().await;
    let old = submit(
        &mut c,
        pb::SubmitJobRequest {
            job_id: "old".into(),
            ..request(&store)
        },
    )
    .await
    .unwrap();
    let mut stale = FakeWorker::register(&coord.addr(), 1).await;
    let task = stale.lease_wait().await;
    c.cancel_job(pb::CancelJobRequest { job_id: old.clone() })
        .await
        .unwrap();
    let hb = stale.heartbeat(vec![task.lease_id.clone()]).await;
    assert_eq!(
        hb.cancelled_lease_ids,
        vec![task.lease_id.clone()],
        "the lease is revoked"
    );
    let s = run_to_success_overwrite(&coord, &store, "new").await;
    assert_eq!(s.tiles_done, s.tiles_total);
    // The stale worker wakes and writes garbage where its lease said.
    let loc = StoreLocation::open(&store).unwrap();
    loc.put(&task.output_key, b"stale garbage".to_vec().into())
        .await
        .unwrap();
    let m = manifest(&store);
    assert!(m.tiles.iter().all(|t| t.output_key != task.output_key));
    let sha = btfstore::blake3_hex(b"stale garbage");
    assert!(!stale.report_done(&task, &sha, 13).await.unwrap_or(false));
    assert_matches_reference(&export(&store, dir.path(), "x").await.unwrap(), "after a stale write");
    coord.stop().await;
}

async fn run_to_success_overwrite(coord: &Coord, store: &str, job_id: &str) -> pb::JobStatusResponse {
    let mut c = coord.client().await;
    let w = Worker::start(&coord.addr(), "w");
    let id = submit(
        &mut c,
        pb::SubmitJobRequest {
            job_id: job_id.into(),
            overwrite: true,
            ..request(store)
        },
    )
    .await
    .unwrap();
    let s = wait_until(&mut c, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    s
}

/// Scenario 5: a committed tile output deleted mid-job is found before the
/// job says "succeeded" and recomputed; one deleted after success is
/// recomputed by resubmitting the same job.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_deleted_committed_tile_is_recomputed_not_reported_succeeded() {
    let dir = tempfile::tempdir().unwrap();
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let store = dir.path().join("out").display().to_string();
    let mut c = coord.client().await;
    let req = pb::SubmitJobRequest {
        job_id: "j".into(),
        ..request(&store)
    };
    let id = submit(&mut c, req.clone()).await.unwrap();
    let w = Worker::start(&coord.addr(), "w");
    let s = wait_until(&mut c, &id, |s| s.tiles_done >= 2).await;
    w.stop().await;
    assert!(s.tiles_done < s.tiles_total, "job ended too soon: {s:?}");
    let loc = StoreLocation::open(&store).unwrap();
    let marker = loc.list(&keys::done_prefix(&id)).await.unwrap()[0].clone();
    let commit: btfstore::manifest::TileCommit = serde_json::from_slice(&loc.get(&marker).await.unwrap()).unwrap();
    loc.delete(&commit.output_key).await.unwrap();
    let w = Worker::start(&coord.addr(), "w2");
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert!(
        s.tiles_computed_here > s.tiles_total,
        "the lost tile was not recomputed: {s:?}"
    );
    assert_matches_reference(&export(&store, dir.path(), "a").await.unwrap(), "after a lost tile");
    // After success: export fails naming the tile; the resubmit repairs it.
    let lost = manifest(&store).tiles[5].output_key.clone();
    loc.delete(&lost).await.unwrap();
    let e = match export(&store, dir.path(), "b").await {
        Ok(_) => panic!("export of a job with a lost tile succeeded"),
        Err(e) => format!("{e:#}"),
    };
    assert!(e.contains(&lost), "{e}");
    assert_eq!(submit(&mut c, req).await.unwrap(), id);
    let s = wait_until(&mut c, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert_matches_reference(&export(&store, dir.path(), "c").await.unwrap(), "after the resubmit");
    coord.stop().await;
}

// ---------------------------------------------------------------------------
// Storage outages (a real S3 server on loopback, stopped and restarted):
// scenario 4 and "work that fails where it should wait".
// ---------------------------------------------------------------------------

struct S3 {
    child: Option<Child>,
    port: u16,
    root: tempfile::TempDir,
}

impl S3 {
    fn start() -> Self {
        let root = tempfile::tempdir().unwrap();
        std::fs::create_dir(root.path().join("chaos")).unwrap();
        let mut s = Self {
            child: None,
            port: free_port(),
            root,
        };
        s.up();
        s
    }

    fn up(&mut self) {
        let child = Command::new("s3s-fs")
            .args(["--host", "127.0.0.1", "--port", &self.port.to_string()])
            .args(["--access-key", "chaoskey", "--secret-key", "chaossecret"])
            .arg(self.root.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("s3s-fs is not installed (tests/run.sh installs it)");
        let t = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(t.elapsed() < Duration::from_secs(20), "s3s-fs did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        self.child = Some(child);
    }

    fn down(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    fn signal(&self, sig: &str) {
        let pid = self.child.as_ref().unwrap().id().to_string();
        assert!(Command::new("kill").args([sig, &pid]).status().unwrap().success());
    }
}

impl Drop for S3 {
    fn drop(&mut self) {
        self.down();
    }
}

/// Scenario 4 (a coordinator restarted while its output store is down
/// waits for the store, then resumes without recomputing committed tiles),
/// an S3 server down for 8 s mid-job, and one paused (SIGSTOP) for 5 s:
/// each job succeeds byte-identically.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn store_outages_pause_jobs_instead_of_failing_them() {
    let mut s3 = S3::start();
    std::env::set_var("AWS_ENDPOINT_URL", format!("http://127.0.0.1:{}", s3.port));
    std::env::set_var("AWS_ACCESS_KEY_ID", "chaoskey");
    std::env::set_var("AWS_SECRET_ACCESS_KEY", "chaossecret");
    std::env::set_var("AWS_REGION", "us-east-1");
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");

    // Restart during an outage.
    let port = free_port();
    let coord = Coord::start(fast(Some(&state)), port).await.unwrap();
    let mut c = coord.client().await;
    let store = "s3://chaos/resume";
    let id = submit(&mut c, request(store)).await.unwrap();
    let w = Worker::start(&coord.addr(), "w");
    let s = wait_until(&mut c, &id, |s| s.tiles_done >= 3).await;
    w.stop().await;
    assert!(s.tiles_done < s.tiles_total, "job ended too soon: {s:?}");
    let committed = s.tiles_done;
    coord.stop().await;
    s3.down();
    let coord = Coord::start(fast(Some(&state)), port).await.unwrap();
    let mut c = coord.client().await;
    let t = Instant::now();
    let s = loop {
        let s = status(&mut c, &id).await;
        if s.message.contains("waiting for the output store") || t.elapsed() > Duration::from_secs(60) {
            break s;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(state_of(&s), JobState::Ingesting, "not waiting for the store: {s:?}");
    assert!(s.message.contains("waiting for the output store"), "{s:?}");
    s3.up();
    let w = Worker::start(&coord.addr(), "w");
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert!(
        s.tiles_computed_here <= s.tiles_total - committed + 1,
        "committed tiles were recomputed: {s:?}"
    );
    assert_matches_reference(
        &export(store, dir.path(), "resume").await.unwrap(),
        "after a restart during an outage",
    );

    // Down for 8 s mid-job, then paused for 5 s.
    for (name, outage) in [("down", "kill"), ("paused", "stop")] {
        let store = format!("s3://chaos/{name}");
        let id = submit(&mut c, request(&store)).await.unwrap();
        wait_until(&mut c, &id, |s| s.tiles_done >= 2).await;
        if outage == "kill" {
            s3.down();
            tokio::time::sleep(Duration::from_secs(8)).await;
            s3.up();
        } else {
            s3.signal("-STOP");
            tokio::time::sleep(Duration::from_secs(5)).await;
            s3.signal("-CONT");
        }
        let s = wait_until(&mut c, &id, |_| false).await;
        assert_eq!(state_of(&s), JobState::Succeeded, "store {name}: {s:?}");
        assert_matches_reference(&export(&store, dir.path(), name).await.unwrap(), name);
    }
    w.stop().await;

    // An object-store state claim: a live holder keeps it, a gone one loses it.
    let s3_state = StoreLocation::open("s3://chaos/state").unwrap();
    let stale = Duration::from_secs(2);
    let held = coordinator::claim::claim(&s3_state, stale).await.unwrap();
    let e = match coordinator::claim::claim(&s3_state, stale).await {
        Ok(_) => panic!("a live claim was taken over"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("in use by another coordinator"), "{e}");
    drop(held); // stops refreshing, as a killed coordinator would
    tokio::time::sleep(stale + Duration::from_millis(500)).await;
    let _taken = coordinator::claim::claim(&s3_state, stale).await.unwrap();

    // A bucket that does not exist fails the submit at once, with the cause.
    let t = Instant::now();
    let e = submit(&mut c, request("s3://no-such-bucket/x")).await.unwrap_err();
    assert!(t.elapsed() < Duration::from_secs(20), "took {:?}", t.elapsed());
    assert!(e.message().contains("no-such-bucket"), "{}", e.message());
    coord.stop().await;
}

// ---------------------------------------------------------------------------
// The lease paths, each on its own (they used to mask each other).
// ---------------------------------------------------------------------------

/// A worker that heartbeats but never reports or extends its lease: the
/// lease expires (well before the worker would count as lost), the tile is
/// retried and the job succeeds; with one attempt the job fails naming the
/// expiry.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unextended_lease_expires_on_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = CoordinatorConfig {
        heartbeat_timeout: Duration::from_secs(120),
        lease_timeout: Duration::from_secs(1),
        ..fast(None)
    };
    let coord = Coord::start(cfg, 0).await.unwrap();
    let mut c = coord.client().await;
    for (attempts, job) in [(1u32, "once"), (3, "thrice")] {
        let store = dir.path().join(job).display().to_string();
        let id = submit(
            &mut c,
            pb::SubmitJobRequest {
                job_id: job.into(),
                max_attempts: attempts,
                ..request(&store)
            },
        )
        .await
        .unwrap();
        let mut silent = FakeWorker::register(&coord.addr(), 1).await;
        let task = silent.lease_wait().await;
        let t = Instant::now();
        // Heartbeats that name no lease: the worker is alive, the lease is not extended.
        let keep_alive = {
            let mut w = FakeWorker {
                client: silent.client.clone(),
                id: silent.id.clone(),
            };
            tokio::spawn(async move {
                loop {
                    w.heartbeat(Vec::new()).await;
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
            })
        };
        if attempts == 1 {
            let s = wait_until(&mut c, &id, |_| false).await;
            assert_eq!(state_of(&s), JobState::Failed, "{s:?}");
            assert!(s.message.contains("lease expired"), "{}", s.message);
            assert!(
                s.message
                    .contains(&format!("tile r{} c{}", task.tile_row, task.tile_col)),
                "{}",
                s.message
            );
        } else {
            let w = Worker::start(&coord.addr(), "honest");
            let s = wait_until(&mut c, &id, |_| false).await;
            w.stop().await;
            assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
            assert!(s.retries >= 1, "{s:?}");
            assert!(
                t.elapsed() < Duration::from_secs(60),
                "recovered only after {:?}",
                t.elapsed()
            );
            assert_matches_reference(
                &export(&store, dir.path(), &format!("export-{job}")).await.unwrap(),
                "after an expired lease",
            );
        }
        keep_alive.abort();
    }
    coord.stop().await;
}

/// A worker that stops heartbeating loses its leases after the heartbeat
/// timeout, long before a (here very long) lease timeout would expire them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_worker_loses_its_lease_before_the_lease_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = CoordinatorConfig {
        heartbeat_timeout: Duration::from_secs(1),
        lease_timeout: Duration::from_secs(600),
        ..fast(None)
    };
    let coord = Coord::start(cfg, 0).await.unwrap();
    let mut c = coord.client().await;
    let store = dir.path().join("out").display().to_string();
    let id = submit(
        &mut c,
        pb::SubmitJobRequest {
            max_attempts: 2,
            ..request(&store)
        },
    )
    .await
    .unwrap();
    let mut gone = FakeWorker::register(&coord.addr(), 1).await;
    let _task = gone.lease_wait().await;
    let t = Instant::now();
    let w = Worker::start(&coord.addr(), "honest");
    let s = wait_until(&mut c, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert!(s.retries >= 1, "{s:?}");
    assert!(
        t.elapsed() < Duration::from_secs(120),
        "recovered after {:?}",
        t.elapsed()
    );
    assert_matches_reference(&export(&store, dir.path(), "x").await.unwrap(), "after a silent worker");
    coord.stop().await;
}

// ---------------------------------------------------------------------------
// Roles, bad reports and bad requests.
// ---------------------------------------------------------------------------

/// A rogue worker asks for 1000 leases (gets the cap), reports tiles done
/// without writing them, and reports a non-hex checksum: nothing of that
/// is committed and the job does not succeed from it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rogue_worker_cannot_commit_what_it_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let mut c = coord.client().await;
    let store = dir.path().join("out").display().to_string();
    let id = submit(&mut c, request(&store)).await.unwrap();
    let mut rogue = FakeWorker::register(&coord.addr(), 1000).await;
    let first = rogue.lease_wait().await;
    let mut tasks = vec![first];
    while let Some(t) = rogue.lease().await {
        tasks.push(t);
        assert!(tasks.len() <= 16);
    }
    assert_eq!(
        tasks.len(),
        CoordinatorConfig::default().max_leases_per_worker,
        "lease cap"
    );
    let e = rogue.report_done(&tasks[0], "not-hex", 10).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    for t in &tasks[1..] {
        let fake_sha = "ab".repeat(32);
        assert!(
            !rogue.report_done(t, &fake_sha, 1234).await.unwrap(),
            "an unwritten tile was accepted"
        );
    }
    let s = status(&mut c, &id).await;
    assert_eq!(s.tiles_done, 0, "{s:?}");
    let w = Worker::start(&coord.addr(), "honest");
    let s = wait_until(&mut c, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert_matches_reference(&export(&store, dir.path(), "x").await.unwrap(), "after a rogue worker");
    coord.stop().await;
}

/// One folder spelled three ways is one output: a second job to it is
/// refused while the first runs. Oversized ids are refused as invalid.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_output_spelled_differently_is_still_one_output() {
    let dir = tempfile::tempdir().unwrap();
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let mut c = coord.client().await;
    let o = dir.path().join("o");
    let first = submit(&mut c, request(&format!("{}/", o.display()))).await.unwrap();
    for spelling in [
        format!("file://{}", o.display()),
        format!("{}/./o", dir.path().display()),
        format!("{}/o/../o", dir.path().display()),
    ] {
        let e = submit(&mut c, request(&spelling)).await.unwrap_err();
        assert_eq!(e.code(), Code::AlreadyExists, "{spelling}: {e:?}");
    }
    let long = "x".repeat(100_000);
    let e = c
        .cancel_job(pb::CancelJobRequest { job_id: long.clone() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(e.message().len() < 500);
    let e = c.job_status(pb::JobStatusRequest { job_id: long }).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    c.cancel_job(pb::CancelJobRequest { job_id: first }).await.unwrap();
    coord.stop().await;
}

/// A corrupt job record at restart stays visible, as failed with the
/// reason; the other jobs resume.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupt_job_record_is_listed_as_failed() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let coord = Coord::start(fast(Some(&state)), 0).await.unwrap();
    let store = dir.path().join("out").display().to_string();
    run_to_success(&coord, &store, "good").await;
    coord.stop().await;
    std::fs::write(state.join("jobs/broken.json"), b"{ not json").unwrap();
    let coord = Coord::start(fast(Some(&state)), 0).await.unwrap();
    let mut c = coord.client().await;
    let s = status(&mut c, "broken").await;
    assert_eq!(state_of(&s), JobState::Failed, "{s:?}");
    assert!(
        s.message.contains("jobs/broken.json") && s.message.contains("unreadable"),
        "{}",
        s.message
    );
    assert_eq!(state_of(&status(&mut c, "good").await), JobState::Succeeded);
    coord.stop().await;
}

/// Two coordinators on one state would both run its jobs: the second is
/// refused, naming the state; once the first stops, a new one starts and
/// resumes. On an object store the claim of a coordinator that is gone
/// (not refreshed) is taken over; a live one is not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_coordinators_cannot_share_one_state() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let first = Coord::start(fast(Some(&state)), 0).await.unwrap();
    let e = match Coord::start(fast(Some(&state)), 0).await {
        Ok(_) => panic!("a second coordinator started on the same state"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        e.contains("in use by another coordinator") && e.contains("state"),
        "{e}"
    );
    first.stop().await;
    let again = Coord::start(fast(Some(&state)), 0).await.unwrap();
    again.stop().await;
}

/// With a client token, the workers' token cannot submit or cancel, and
/// the client token cannot lease tiles; each does its own part.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_and_client_tokens_keep_their_roles() {
    let dir = tempfile::tempdir().unwrap();
    let client_token = ClusterToken::new("client-only-token-abcdefghijklmnop", "test").unwrap();
    let coord = Coord::start_with(
        fast(None),
        0,
        proto::TokenCheck::with_roles(token(), client_token.clone()),
    )
    .await
    .unwrap();
    let store = dir.path().join("out").display().to_string();
    let mut as_worker = coord.client().await;
    let e = submit(&mut as_worker, request(&store)).await.unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    let mut as_client = proto::connect(&coord.addr(), &client_token, None).await.unwrap();
    let e = as_client
        .register_worker(pb::RegisterWorkerRequest::default())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    let id = submit(&mut as_client, request(&store)).await.unwrap();
    let e = as_worker
        .cancel_job(pb::CancelJobRequest { job_id: id.clone() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
    let w = Worker::start(&coord.addr(), "w");
    let s = wait_until(&mut as_client, &id, |_| false).await;
    w.stop().await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert_matches_reference(&export(&store, dir.path(), "x").await.unwrap(), "with separate tokens");
    coord.stop().await;
}

// ---------------------------------------------------------------------------
// Processes killed, stopped and terminated (the faults that already passed
// before issue 17, kept passing).
// ---------------------------------------------------------------------------

/// A worker SIGSTOPped mid-tile loses its lease (the other worker finishes
/// the job), and when it wakes its late write lands on its own key and is
/// not committed; a worker SIGTERMed mid-tile finishes its tile and leaves.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stopped_and_terminated_workers_lose_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let tf = common::cluster::token_file(dir.path(), TOKEN);
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let addr = coord.addr();
    let mut c = coord.client().await;
    let store = dir.path().join("stop").display().to_string();
    let frozen = spawn_worker(&addr, &tf, "frozen");
    let other = spawn_worker(&addr, &tf, "other");
    let id = submit(&mut c, request(&store)).await.unwrap();
    wait_until(&mut c, &id, |s| s.tiles_done >= 2).await;
    frozen.signal("-STOP");
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    frozen.signal("-CONT");
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert_matches_reference(
        &export(&store, dir.path(), "x-stop").await.unwrap(),
        "after a SIGSTOPped worker",
    );

    let store = dir.path().join("term").display().to_string();
    let id = submit(&mut c, request(&store)).await.unwrap();
    wait_until(&mut c, &id, |s| s.tiles_done >= 2).await;
    frozen.signal("-TERM");
    let mut frozen = frozen;
    let t = Instant::now();
    let code = loop {
        if let Some(code) = frozen.0.try_wait().unwrap() {
            break code;
        }
        assert!(t.elapsed() < Duration::from_secs(60), "a SIGTERMed worker did not stop");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(code.success(), "{code:?}");
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert_matches_reference(
        &export(&store, dir.path(), "x-term").await.unwrap(),
        "after a SIGTERMed worker",
    );
    drop(other);
    coord.stop().await;
}

/// The coordinator killed mid-ingest re-ingests at restart; the coordinator
/// and its only worker killed together mid-job resume from the committed
/// tiles. Both jobs export byte-identically.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_coordinators_resume_mid_ingest_and_mid_job() {
    let dir = tempfile::tempdir().unwrap();
    let tf = common::cluster::token_file(dir.path(), TOKEN);
    let state = dir.path().join("state");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let coord = spawn_coordinator(port, &state, &tf);
    let mut c = common::cluster::connect_retrying(&addr, &token()).await;
    let ingest_store = dir.path().join("ingest").display().to_string();
    let ingesting = submit(&mut c, request(&ingest_store)).await.unwrap();
    assert_eq!(state_of(&status(&mut c, &ingesting).await), JobState::Ingesting);
    drop(coord); // SIGKILL mid-ingest
    let coord = spawn_coordinator(port, &state, &tf);
    let mut c = common::cluster::connect_retrying(&addr, &token()).await;
    let w = spawn_worker(&addr, &tf, "w1");
    let s = wait_until(&mut c, &ingesting, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert_matches_reference(
        &export(&ingest_store, dir.path(), "x-ingest").await.unwrap(),
        "after a kill mid-ingest",
    );

    let job_store = dir.path().join("job").display().to_string();
    let id = submit(&mut c, request(&job_store)).await.unwrap();
    wait_until(&mut c, &id, |s| s.tiles_done >= 3).await;
    drop(w);
    drop(coord); // both SIGKILLed
    let _coord = spawn_coordinator(port, &state, &tf);
    let mut c = common::cluster::connect_retrying(&addr, &token()).await;
    let _w = spawn_worker(&addr, &tf, "w2");
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
    assert!(
        s.tiles_computed_here < s.tiles_total,
        "committed tiles were recomputed: {s:?}"
    );
    assert_matches_reference(
        &export(&job_store, dir.path(), "x-job").await.unwrap(),
        "after both were killed",
    );
}

/// Many jobs at once (more than the ingest slots), submitted before any
/// worker exists, a duplicate submit of one of them, and more workers than
/// cores: every job succeeds byte-identically.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_jobs_late_workers_and_saturated_cores() {
    let dir = tempfile::tempdir().unwrap();
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let mut c = coord.client().await;
    let mut jobs = Vec::new();
    for i in 0..5 {
        let store = dir.path().join(format!("o{i}")).display().to_string();
        let req = pb::SubmitJobRequest {
            job_id: format!("many-{i}"),
            ..request(&store)
        };
        let id = submit(&mut c, req.clone()).await.unwrap();
        // The same request again is the same job; a different one under its id is refused.
        assert_eq!(submit(&mut c, req.clone()).await.unwrap(), id);
        let other = pb::SubmitJobRequest { tile_size: 16, ..req };
        assert_eq!(submit(&mut c, other).await.unwrap_err().code(), Code::AlreadyExists);
        jobs.push((id, store));
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    let workers: Vec<Worker> = (0..6).map(|i| Worker::start(&coord.addr(), &format!("w{i}"))).collect();
    for (id, store) in &jobs {
        let s = wait_until(&mut c, id, |_| false).await;
        assert_eq!(state_of(&s), JobState::Succeeded, "{s:?}");
        assert_matches_reference(&export(store, dir.path(), &format!("x-{id}")).await.unwrap(), id);
    }
    for w in workers {
        w.stop().await;
    }
    coord.stop().await;
}

/// A coordinator does not listen on a network interface in plaintext
/// unless told to (the token would cross the network in the clear).
#[test]
fn plaintext_on_a_network_interface_needs_an_explicit_flag() {
    let dir = tempfile::tempdir().unwrap();
    let tf = common::cluster::token_file(dir.path(), TOKEN);
    let out = Command::new(env!("CARGO_BIN_EXE_btf"))
        .args(["coordinator", "--listen", "0.0.0.0:0", "--token-file"])
        .arg(&tf)
        .arg("--state")
        .arg(dir.path().join("state"))
        .env("BTF_LOG", "error")
        .env_remove("BTF_ALLOW_PLAINTEXT_NETWORK")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("without TLS") && err.contains("--allow-plaintext-network"),
        "{err}"
    );
}

/// A tmpfs mounted for one test (unmounted when dropped).
struct SmallDisk(PathBuf);

impl SmallDisk {
    /// `None` (the test says why) where mounting is not permitted.
    fn mount(path: &Path, size: &str) -> Option<Self> {
        std::fs::create_dir_all(path).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(path)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("SKIPPED: mounting a tmpfs is not permitted here; the disk-full and read-only scenarios need it");
            return None;
        }
        Some(Self(path.to_path_buf()))
    }

    /// Remounts with `opts`, retrying for up to 10 s: the kernel refuses a
    /// read-only remount ("mount point is busy") while a file on the disk is
    /// open for writing, as a tile being written may be at that instant
    /// (a flake seen in CI on 2026-12-18). When the disk turns read-only
    /// does not matter to the scenario, only that it does mid-job.
    async fn remount(&self, opts: &str) {
        for attempt in 0.. {
            let ok = Command::new("mount")
                .args(["-o", &format!("remount,{opts}")])
                .arg(&self.0)
                .status()
                .unwrap();
            if ok.success() {
                return;
            }
            assert!(attempt < 100, "remount {opts}: still refused after 10 s");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// The output's disk fills up mid-job, and later turns read-only for 8 s:
/// the job pauses (nothing is retried to exhaustion), and goes on when
/// space is freed or writes come back; both exports are identical.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_or_read_only_disk_pauses_the_job() {
    let dir = tempfile::tempdir().unwrap();
    // Room for the ingest (~11 MB of tile inputs) but not for the outputs.
    let Some(disk) = SmallDisk::mount(&dir.path().join("disk"), "16m") else {
        return;
    };
    let coord = Coord::start(fast(None), 0).await.unwrap();
    let mut c = coord.client().await;
    let store = dir.path().join("disk/out").display().to_string();
    let id = submit(&mut c, request(&store)).await.unwrap();
    let w = Worker::start(&coord.addr(), "w");
    // Wait until the disk is full: the job is running and stops making progress.
    let t = Instant::now();
    let mut last = (0, Instant::now());
    loop {
        let s = status(&mut c, &id).await;
        assert!(!ended(&s), "the job ended on a full disk: {s:?}");
        if s.tiles_done != last.0 {
            last = (s.tiles_done, Instant::now());
        } else if state_of(&s) == JobState::Running && last.1.elapsed() > Duration::from_secs(4) {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(120), "the disk never filled: {s:?}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let stalled = status(&mut c, &id).await;
    assert!(stalled.tiles_done < stalled.tiles_total, "{stalled:?}");
    disk.remount("size=400m").await;
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "after the disk was grown: {s:?}");
    assert_matches_reference(
        &export(&store, dir.path(), "x-full").await.unwrap(),
        "after a full disk",
    );

    let store = dir.path().join("disk/ro").display().to_string();
    let id = submit(&mut c, request(&store)).await.unwrap();
    wait_until(&mut c, &id, |s| s.tiles_done >= 2).await;
    disk.remount("ro").await;
    tokio::time::sleep(Duration::from_secs(8)).await;
    disk.remount("rw").await;
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Succeeded, "after 8 s read-only: {s:?}");
    assert_matches_reference(
        &export(&store, dir.path(), "x-ro").await.unwrap(),
        "after a read-only disk",
    );
    w.stop().await;
    coord.stop().await;
}

/// An output written before the digests became BLAKE3 (manifest format
/// version 1, SHA-256 digests in `*_sha256` fields) still exports, its
/// tiles verified with SHA-256, and a corrupt tile is still caught; the
/// coordinator does not resume such a job (its workers check BLAKE3) but
/// fails it with a message naming the version, leaving the output as it was.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_version_1_output_still_exports_and_is_not_resumed() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let coord = Coord::start(fast(Some(&state)), 0).await.unwrap();
    let store = dir.path().join("out").display().to_string();
    run_to_success(&coord, &store, "old").await;
    coord.stop().await;
    // Rewrite the manifest as version 1 wrote it.
    let root = Path::new(&store);
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join(keys::MANIFEST)).unwrap()).unwrap();
    let sha_of = |key: &str| btfstore::sha256_hex(&std::fs::read(root.join(key)).unwrap());
    m["format_version"] = 1.into();
    let plan_key = m["plan_key"].as_str().unwrap().to_string();
    let o = m.as_object_mut().unwrap();
    o.remove("plan_blake3");
    o.insert("plan_sha256".into(), sha_of(&plan_key).into());
    for t in o["tiles"].as_array_mut().unwrap() {
        let t = t.as_object_mut().unwrap();
        let (input, output) = (
            t["input_key"].as_str().unwrap().to_string(),
            t["output_key"].as_str().unwrap().to_string(),
        );
        t.remove("input_blake3");
        t.remove("output_blake3");
        t.insert("input_sha256".into(), sha_of(&input).into());
        t.insert("output_sha256".into(), sha_of(&output).into());
    }
    std::fs::write(root.join(keys::MANIFEST), serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    assert_eq!(manifest(&store).digest_name(), "SHA-256");
    let b = export(&store, dir.path(), "v1").await.unwrap();
    assert_matches_reference(&b, "export of a version-1 output");

    // A coordinator of this version, on the same state: a resubmit of the
    // job reopens it, which is refused, naming the version.
    let coord = Coord::start(fast(Some(&state)), 0).await.unwrap();
    let before = snapshot(root);
    let mut c = coord.client().await;
    let id = submit(
        &mut c,
        pb::SubmitJobRequest {
            job_id: "old".into(),
            ..request(&store)
        },
    )
    .await
    .unwrap();
    let s = wait_until(&mut c, &id, |_| false).await;
    assert_eq!(state_of(&s), JobState::Failed, "{s:?}");
    assert!(
        s.message.contains("format version 1") && s.message.contains("SHA-256") && s.message.contains("export"),
        "{}",
        s.message
    );
    let after = snapshot(root);
    let changed: Vec<_> = after
        .iter()
        .filter(|f| !before.contains(f))
        .map(|f| f.0.display().to_string())
        .collect();
    assert!(before == after, "the version-1 output was changed: {changed:?}");

    // A tile that does not match its SHA-256 is refused by the export.
    let first = manifest(&store).tiles[0].output_key.clone();
    let mut bytes = std::fs::read(root.join(&first)).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(root.join(&first), bytes).unwrap();
    let Err(e) = export(&store, dir.path(), "v1-corrupt").await else {
        panic!("a corrupt tile exported")
    };
    let e = format!("{e:#}");
    assert!(e.contains(&first) && e.contains("SHA-256"), "{e}");
    coord.stop().await;
}
