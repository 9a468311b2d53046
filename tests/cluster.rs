//! The cluster end to end on loopback (two cores): coordinator + workers
//! reproduce the single-process reconstruction bit for bit (local store
//! and a real S3 server), survive a killed worker process and a restarted
//! coordinator process without recomputing finished tiles, fail a job
//! whose tile input is corrupt after the bounded retries (naming the
//! tile), refuse a wrong token, and speak TLS with certificate files.

mod common;

use common::cluster::{assert_bitwise_equal, free_port, spawn_coordinator, spawn_worker};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use btfeval::reconstruct::{reconstruct_archive, ReconstructOptions};
use btfio::FullBtf;
use btfio::{write_btf, ArchiveForm, BtfArchive};
use btfstore::{keys, StoreLocation};
use coordinator::CoordinatorConfig;
use planner::SamplingPlan;
use proto::pb::{self, JobState};
use proto::ClusterToken;

const TILE: usize = 8;
const TOKEN: &str = "integration-test-token-0123456789";

fn input() -> PathBuf {
    common::shared_file("leather-dark-32.ubo2003.zip")
}

fn plan() -> SamplingPlan {
    SamplingPlan::uniform(&planner::Layout::ubo2003(), 900)
}

fn opts() -> ReconstructOptions {
    ReconstructOptions {
        tile: TILE,
        ..ReconstructOptions::default()
    }
}

/// The single-process reconstruction, written as EXR and read back (the
/// cluster's output is half-float too).
fn single_process(dir: &Path) -> FullBtf {
    let archive = BtfArchive::open(input(), None).unwrap();
    let (out, _) = reconstruct_archive(&archive, &plan(), &opts(), &indicatif::ProgressBar::hidden()).unwrap();
    let path = dir.join("single");
    write_btf(&path, &out.layout, ArchiveForm::ExrFolder, |l, v| Ok(out.image(l, v))).unwrap();
    FullBtf::load(&BtfArchive::open(&path, None).unwrap(), 1 << 34).unwrap()
}

fn token() -> ClusterToken {
    ClusterToken::new(TOKEN, "test").unwrap()
}

fn submit_request(output: &str) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        input: input().display().to_string(),
        plan_json: plan().to_json(),
        output: output.into(),
        tile_size: TILE as u32,
        ..Default::default()
    }
}

fn fast_config() -> CoordinatorConfig {
    CoordinatorConfig {
        heartbeat_interval: Duration::from_millis(300),
        heartbeat_timeout: Duration::from_secs(2),
        lease_timeout: Duration::from_secs(10),
        retry_backoff: Duration::from_millis(50),
        tick: Duration::from_millis(100),
        ..CoordinatorConfig::default()
    }
}

/// Submits the standard test job to `store`; returns its id.
async fn submit(client: &mut proto::CoordinatorClient, store: &str) -> String {
    client
        .submit_job(submit_request(store))
        .await
        .unwrap()
        .into_inner()
        .job_id
}

async fn status(client: &mut proto::CoordinatorClient, id: &str) -> pb::JobStatusResponse {
    client
        .job_status(pb::JobStatusRequest { job_id: id.into() })
        .await
        .unwrap()
        .into_inner()
}

/// Polls until `pred` holds or the job ends; returns the last status.
async fn wait_until(
    client: &mut proto::CoordinatorClient,
    id: &str,
    pred: impl Fn(&pb::JobStatusResponse) -> bool,
) -> pb::JobStatusResponse {
    let t = Instant::now();
    loop {
        let s = status(client, id).await;
        let state = JobState::try_from(s.state).unwrap();
        if pred(&s) || matches!(state, JobState::Succeeded | JobState::Failed | JobState::Cancelled) {
            return s;
        }
        assert!(t.elapsed() < Duration::from_secs(300), "job {id} stuck: {s:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn exported(store: &str, dir: &Path, name: &str) -> FullBtf {
    let out = dir.join(name);
    btf::cluster::export_job(
        &StoreLocation::open(store).unwrap(),
        &out,
        ArchiveForm::ExrFolder,
        btfio::codec::ExrCompression::Zip,
        1 << 34,
    )
    .await
    .unwrap();
    FullBtf::load(&BtfArchive::open(&out, None).unwrap(), 1 << 34).unwrap()
}

/// A real S3 server on loopback: `s3s-fs` (installed by .ci/run).
struct S3Server {
    child: Child,
    endpoint: String,
    _root: tempfile::TempDir,
}

impl Drop for S3Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_s3() -> S3Server {
    let root = tempfile::tempdir().unwrap();
    std::fs::create_dir(root.path().join("btf-test")).unwrap();
    let port = free_port();
    let child = Command::new("s3s-fs")
        .args(["--host", "127.0.0.1", "--port", &port.to_string()])
        .args(["--access-key", "btftestkey", "--secret-key", "btftestsecret"])
        .arg(root.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("s3s-fs is not installed: `cargo install s3s-fs --version 0.14.1 --features binary` (.ci/run does)");
    let t = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t.elapsed() < Duration::from_secs(20), "s3s-fs did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    S3Server {
        child,
        endpoint: format!("http://127.0.0.1:{port}"),
        _root: root,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_workers_reproduce_single_process_on_local_and_s3_stores() {
    let dir = tempfile::tempdir().unwrap();
    let reference = single_process(dir.path());
    let s3 = start_s3();
    // object_store reads these; no other test in this binary uses S3.
    std::env::set_var("AWS_ENDPOINT_URL", &s3.endpoint);
    std::env::set_var("AWS_ACCESS_KEY_ID", "btftestkey");
    std::env::set_var("AWS_SECRET_ACCESS_KEY", "btftestsecret");
    std::env::set_var("AWS_REGION", "us-east-1");
    let cluster = btf::cluster::EmbeddedCluster::start(2, 2, fast_config()).await.unwrap();
    let mut client = cluster.client().await.unwrap();
    let local = dir.path().join("store").display().to_string();
    for (store, name) in [(local.as_str(), "local"), ("s3://btf-test/jobs/one", "s3")] {
        let s = btf::cluster::submit_and_wait(&mut client, submit_request(store), &indicatif::ProgressBar::hidden())
            .await
            .unwrap_or_else(|e| panic!("{name} job: {e:#}"));
        assert_eq!(s.tiles_done, 16, "{name}: {s:?}");
        assert_eq!(s.tiles_computed_here, 16);
        let out = exported(store, dir.path(), name).await;
        assert_bitwise_equal(&reference, &out, name);
    }
    // The S3 job really went to S3: its manifest is there and names 16 tiles.
    let s3loc = StoreLocation::open("s3://btf-test/jobs/one").unwrap();
    let manifest = btfstore::JobManifest::from_json(&s3loc.get(keys::MANIFEST).await.unwrap(), "m").unwrap();
    assert_eq!(manifest.tiles_done(), 16);
    assert!(
        manifest.estimated_rmse.is_some_and(|e| e > 0.0),
        "a job estimates its error"
    );

    // The input itself from S3, and no plan: the coordinator fetches the
    // archive and plans from slices cut out of it (a full BTF).
    let inputs = StoreLocation::open("s3://btf-test/inputs").unwrap();
    let zip = std::fs::read(common::shared_file("weave-gold-16.exr.zip")).unwrap();
    inputs.put("weave-gold-16.exr.zip", zip.into()).await.unwrap();
    let req = pb::SubmitJobRequest {
        input: "s3://btf-test/inputs/weave-gold-16.exr.zip".into(),
        output: "s3://btf-test/jobs/planned".into(),
        tile_size: 8,
        planner: "hybrid".into(),
        skip_estimate: true,
        ..Default::default()
    };
    let s = btf::cluster::submit_and_wait(&mut client, req, &indicatif::ProgressBar::hidden())
        .await
        .unwrap();
    assert_eq!((s.tiles_done, s.tiles_total), (4, 4));
    let fraction = s.pairs_planned as f64 / 6561.0;
    assert!((0.12..=0.30).contains(&fraction), "planned {} pairs", s.pairs_planned);
    let planned = StoreLocation::open("s3://btf-test/jobs/planned").unwrap();
    let plan =
        SamplingPlan::from_json(std::str::from_utf8(&planned.get(&keys::plan(&s.job_id)).await.unwrap()).unwrap())
            .unwrap();
    assert_eq!(plan.pairs.len() as u32, s.pairs_planned);
    assert_eq!(plan.parameters["strategy"], "hybrid", "{}", plan.parameters);
    let manifest = btfstore::JobManifest::from_json(&planned.get(keys::MANIFEST).await.unwrap(), "m").unwrap();
    assert_eq!(manifest.estimated_rmse, None, "skip_estimate: no estimate at ingest");
    // The adaptive planner measures its rounds from the same input.
    let req = pb::SubmitJobRequest {
        input: "s3://btf-test/inputs/weave-gold-16.exr.zip".into(),
        output: "s3://btf-test/jobs/adaptive".into(),
        tile_size: 8,
        planner: "adaptive".into(),
        ..Default::default()
    };
    let s = btf::cluster::submit_and_wait(&mut client, req, &indicatif::ProgressBar::hidden())
        .await
        .unwrap();
    assert_eq!((s.tiles_done, s.tiles_total), (4, 4));
    let adaptive = StoreLocation::open("s3://btf-test/jobs/adaptive").unwrap();
    let plan =
        SamplingPlan::from_json(std::str::from_utf8(&adaptive.get(&keys::plan(&s.job_id)).await.unwrap()).unwrap())
            .unwrap();
    assert_eq!(plan.parameters["strategy"], "adaptive", "{}", plan.parameters);
    assert_eq!(plan.parameters["complete"], true);
    assert_eq!(plan.pairs.len() as u32, s.pairs_planned);
    // A bad input URL fails the job with the URL in the message.
    let req = pb::SubmitJobRequest {
        input: "s3://btf-test/inputs/missing.zip".into(),
        output: "s3://btf-test/jobs/missing".into(),
        ..Default::default()
    };
    let e = btf::cluster::submit_and_wait(&mut client, req, &indicatif::ProgressBar::hidden())
        .await
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.zip") && e.contains("ingest failed"), "{e}");
    cluster.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_worker_process_does_not_lose_the_job() {
    let dir = tempfile::tempdir().unwrap();
    let reference = single_process(dir.path());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let coord = coordinator::serve(fast_config(), listener, token(), None, std::future::pending())
        .await
        .unwrap();
    let addr = coord.addr.to_string();
    let tf = common::cluster::token_file(dir.path(), TOKEN);
    let mut doomed = spawn_worker(&addr, &tf, "doomed");
    let survivor = spawn_worker(&addr, &tf, "survivor");
    let mut client = proto::connect(&addr, &token(), None).await.unwrap();
    let store = dir.path().join("store").display().to_string();
    let id = submit(&mut client, &store).await;
    let s = wait_until(&mut client, &id, |s| s.tiles_done >= 2).await;
    assert!(s.tiles_done < s.tiles_total, "job ended before the kill: {s:?}");
    doomed.0.kill().unwrap(); // SIGKILL: no goodbye, its lease must time out
    doomed.0.wait().unwrap();
    let s = wait_until(&mut client, &id, |_| false).await;
    assert_eq!(JobState::try_from(s.state).unwrap(), JobState::Succeeded, "{s:?}");
    assert_eq!(s.tiles_done, s.tiles_total);
    eprintln!("killed-worker job: {} retries", s.retries);
    assert_bitwise_equal(
        &reference,
        &exported(&store, dir.path(), "out").await,
        "after a killed worker",
    );
    drop(survivor);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_coordinator_resumes_without_recomputing_finished_tiles() {
    let dir = tempfile::tempdir().unwrap();
    let reference = single_process(dir.path());
    let tf = common::cluster::token_file(dir.path(), TOKEN);
    let state = dir.path().join("state");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let mut first = spawn_coordinator(port, &state, &tf);
    let worker = spawn_worker(&addr, &tf, "w");
    let mut client = common::cluster::connect_retrying(&addr, &token()).await;
    let store = dir.path().join("store").display().to_string();
    let id = submit(&mut client, &store).await;
    let s = wait_until(&mut client, &id, |s| s.tiles_done >= 3).await;
    assert!(s.tiles_done < s.tiles_total, "job ended before the restart: {s:?}");
    first.0.kill().unwrap();
    first.0.wait().unwrap();
    // What is committed now is what the restarted coordinator must not redo.
    let committed = StoreLocation::open(&store)
        .unwrap()
        .list(&keys::done_prefix(&id))
        .await
        .unwrap()
        .len() as u32;
    assert!(committed >= 3);
    let _second = spawn_coordinator(port, &state, &tf);
    let mut client = common::cluster::connect_retrying(&addr, &token()).await;
    let s = wait_until(&mut client, &id, |_| false).await;
    assert_eq!(JobState::try_from(s.state).unwrap(), JobState::Succeeded, "{s:?}");
    assert_eq!(
        s.tiles_computed_here,
        s.tiles_total - committed,
        "the restarted coordinator recomputed finished tiles: {s:?}"
    );
    assert_bitwise_equal(
        &reference,
        &exported(&store, dir.path(), "out").await,
        "after a restart",
    );
    drop(worker);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupt_tile_input_fails_the_job_naming_the_tile() {
    let dir = tempfile::tempdir().unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let coord = coordinator::serve(fast_config(), listener, token(), None, std::future::pending())
        .await
        .unwrap();
    let addr = coord.addr.to_string();
    let mut client = proto::connect(&addr, &token(), None).await.unwrap();
    let store = dir.path().join("store").display().to_string();
    let id = submit(&mut client, &store).await;
    // No worker yet: the job waits, ingested, for us to damage one input.
    let s = wait_until(&mut client, &id, |s| s.state == JobState::Running as i32).await;
    assert_eq!(s.tiles_total, 16);
    let loc = StoreLocation::open(&store).unwrap();
    let key = keys::tile_input(&id, 1, 2);
    let mut bytes = loc.get(&key).await.unwrap().to_vec();
    bytes[100] ^= 0xff;
    loc.put(&key, bytes.into()).await.unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let w = tokio::spawn(worker::run(
        worker::WorkerConfig {
            coordinator: addr.clone(),
            token: token(),
            tls: None,
            threads: 2,
            name: "w".into(),
            stores: Default::default(),
        },
        async move {
            let _ = rx.await;
        },
    ));
    let s = wait_until(&mut client, &id, |_| false).await;
    assert_eq!(JobState::try_from(s.state).unwrap(), JobState::Failed, "{s:?}");
    assert!(
        s.message.contains("tile r1 c2") && s.message.contains("3 attempts") && s.message.contains(&key),
        "{}",
        s.message
    );
    // Nothing else lost: every tile reported done is committed with its output.
    let done = loc.list(&keys::done_prefix(&id)).await.unwrap();
    assert_eq!(done.len() as u32, s.tiles_done);
    for d in &done {
        let c: btfstore::manifest::TileCommit = serde_json::from_slice(&loc.get(d).await.unwrap()).unwrap();
        assert!(loc.exists(&c.output_key).await.unwrap());
    }
    tx.send(()).unwrap();
    w.await.unwrap().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_token_is_refused() {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let coord = coordinator::serve(fast_config(), listener, token(), None, std::future::pending())
        .await
        .unwrap();
    let addr = coord.addr.to_string();
    let wrong = ClusterToken::new("not-the-cluster-token-000000", "test").unwrap();
    let err = worker::run(
        worker::WorkerConfig {
            coordinator: addr.clone(),
            token: wrong.clone(),
            tls: None,
            threads: 1,
            name: "intruder".into(),
            stores: Default::default(),
        },
        std::future::pending(),
    )
    .await
    .unwrap_err();
    assert!(err.to_string().contains("refused"), "{err}");
    let mut c = proto::connect(&addr, &wrong, None).await.unwrap();
    let e = c.list_jobs(pb::ListJobsRequest {}).await.unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unauthenticated);
    // The right token works on the same server.
    let mut c = proto::connect(&addr, &token(), None).await.unwrap();
    assert!(c.list_jobs(pb::ListJobsRequest {}).await.is_ok());
}

/// A CA and a server certificate for localhost / 127.0.0.1, made with the
/// openssl command line.
fn make_certs(dir: &Path) {
    let run = |args: &[&str]| {
        let out = Command::new("openssl")
            .current_dir(dir)
            .args(args)
            .output()
            .expect("openssl is needed for the TLS test");
        assert!(
            out.status.success(),
            "openssl {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=btf-test-ca",
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign",
    ]);
    run(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=localhost",
    ]);
    std::fs::write(
        dir.join("ext.cnf"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n",
    )
    .unwrap();
    run(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
    ]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_certificate_files_works_and_plaintext_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    make_certs(dir.path());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let tls = proto::ServerTls {
        cert: dir.path().join("server.pem"),
        key: dir.path().join("server.key"),
    };
    let coord = coordinator::serve(fast_config(), listener, token(), Some(tls), std::future::pending())
        .await
        .unwrap();
    let addr = coord.addr.to_string();
    let client_tls = proto::ClientTls {
        ca: dir.path().join("ca.pem"),
        domain: Some("localhost".into()),
    };
    let mut c = proto::connect(&addr, &token(), Some(&client_tls)).await.unwrap();
    assert!(c.list_jobs(pb::ListJobsRequest {}).await.is_ok());
    // A plaintext client gets nowhere.
    let plain = match proto::connect(&addr, &token(), None).await {
        Ok(mut c) => c.list_jobs(pb::ListJobsRequest {}).await.is_err(),
        Err(_) => true,
    };
    assert!(plain, "a plaintext request was answered by a TLS coordinator");
    // A plaintext worker stops with the reason instead of retrying forever.
    let err = tokio::time::timeout(
        Duration::from_secs(60),
        worker::run(
            worker::WorkerConfig {
                coordinator: addr.clone(),
                token: token(),
                tls: None,
                threads: 1,
                name: "plain".into(),
                stores: Default::default(),
            },
            std::future::pending(),
        ),
    )
    .await
    .expect("a plaintext worker kept retrying against a TLS coordinator")
    .unwrap_err()
    .to_string();
    assert!(err.contains("does not speak") && err.contains("--tls-ca"), "{err}");
    // A worker over TLS does real work: it registers (its heartbeat needs it).
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let w = tokio::spawn(worker::run(
        worker::WorkerConfig {
            coordinator: addr.clone(),
            token: token(),
            tls: Some(client_tls),
            threads: 1,
            name: "tls".into(),
            stores: Default::default(),
        },
        async move {
            let _ = rx.await;
        },
    ));
    let t = Instant::now();
    loop {
        if coord.shared.worker_count() == 1 {
            break;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "the TLS worker never registered");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tx.send(()).unwrap();
    w.await.unwrap().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_job_stays_cancelled_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = || CoordinatorConfig {
        state: Some(StoreLocation::open(dir.path().join("state").to_str().unwrap()).unwrap()),
        ..fast_config()
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let coord = coordinator::serve(cfg(), listener, token(), None, async move {
        let _ = stopped.await;
    })
    .await
    .unwrap();
    let mut c = proto::connect(&coord.addr.to_string(), &token(), None).await.unwrap();
    // Two jobs whose ids sort against their submission order ("z…" first).
    let mut ids = Vec::new();
    for (name, folder) in [("z-first", "store"), ("a-second", "store2")] {
        let store = dir.path().join(folder).display().to_string();
        let mut req = submit_request(&store);
        req.job_id = name.into();
        let id = c.submit_job(req).await.unwrap().into_inner().job_id;
        wait_until(&mut c, &id, |s| s.state == JobState::Running as i32).await;
        assert!(
            c.cancel_job(pb::CancelJobRequest { job_id: id.clone() })
                .await
                .unwrap()
                .into_inner()
                .cancelled
        );
        ids.push(id);
    }
    let id = ids[0].clone();
    // An ended job's clock stops: its status no longer changes.
    let before = status(&mut c, &id).await;
    tokio::time::sleep(Duration::from_millis(50)).await;
    let again = status(&mut c, &id).await;
    assert_eq!(
        (before.elapsed_s, before.tiles_per_s),
        (again.elapsed_s, again.tiles_per_s)
    );
    assert!(before.tiles_total > 0);
    stop.send(()).unwrap();
    coord.join().await.unwrap();
    // A new coordinator on the same state lists it as cancelled and leases nothing.
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let coord = coordinator::serve(cfg(), listener, token(), None, std::future::pending())
        .await
        .unwrap();
    let mut c = proto::connect(&coord.addr.to_string(), &token(), None).await.unwrap();
    let s = status(&mut c, &id).await;
    assert_eq!(JobState::try_from(s.state).unwrap(), JobState::Cancelled, "{s:?}");
    // … with the tiles and elapsed time it ended with, in submission order.
    assert_eq!(
        (s.tiles_total, s.tiles_done),
        (before.tiles_total, before.tiles_done),
        "{s:?}"
    );
    assert!((s.elapsed_s - before.elapsed_s).abs() < 0.5, "{s:?} vs {before:?}");
    let listed: Vec<String> = c
        .list_jobs(pb::ListJobsRequest {})
        .await
        .unwrap()
        .into_inner()
        .jobs
        .into_iter()
        .map(|j| j.job_id)
        .collect();
    assert_eq!(listed, ids);
    // A worker of another cluster protocol (one from before BLAKE3
    // digests sends none) is refused by name, not leased tiles it would
    // fail on a checksum.
    let e = c
        .register_worker(pb::RegisterWorkerRequest {
            name: "old-worker".into(),
            threads: 1,
            max_leases: 1,
            version: "0.0.9".into(),
            protocol: 0,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e:?}");
    assert!(
        e.message().contains("old-worker") && e.message().contains("protocol 0"),
        "{}",
        e.message()
    );
    let w = c
        .register_worker(pb::RegisterWorkerRequest {
            name: "w".into(),
            threads: 1,
            max_leases: 1,
            version: String::new(),
            protocol: proto::PROTOCOL_VERSION,
        })
        .await
        .unwrap()
        .into_inner();
    let lease = c
        .lease_tile(pb::LeaseTileRequest { worker_id: w.worker_id })
        .await
        .unwrap()
        .into_inner();
    assert!(lease.task.is_none(), "a cancelled job handed out a tile");
}

/// `auto_interpolation`: the coordinator chooses at ingest from the
/// planned images what `btf reconstruct --interpolation auto` chooses, and
/// the manifest records the choice and every candidate's estimate.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auto_interpolation_is_chosen_at_ingest_as_in_a_single_process() {
    let dir = tempfile::tempdir().unwrap();
    let archive = BtfArchive::open(input(), None).unwrap();
    let crop = btfeval::estimate::PlannedCrop::read(&archive, &plan()).unwrap();
    let choice = crop
        .choose_auto(
            archive.layout(),
            &plan(),
            btfeval::estimate::AutoBasis::MaterialPlans,
            planner::ValueClamp::Local,
            planner::estimate::EstimateConfig::default(),
            None,
            (None, None),
        )
        .unwrap();
    let cluster = btf::cluster::EmbeddedCluster::start(2, 2, fast_config()).await.unwrap();
    let mut client = cluster.client().await.unwrap();
    let store = dir.path().join("store").display().to_string();
    let req = pb::SubmitJobRequest {
        auto_interpolation: true,
        ..submit_request(&store)
    };
    let s = btf::cluster::submit_and_wait(&mut client, req, &indicatif::ProgressBar::hidden())
        .await
        .unwrap();
    assert_eq!(s.tiles_done, s.tiles_total);
    let location = StoreLocation::open(&store).unwrap();
    let manifest = btfstore::JobManifest::from_json(&location.get(keys::MANIFEST).await.unwrap(), "m").unwrap();
    assert_eq!(manifest.settings.interpolation, choice.interpolation);
    assert_eq!(manifest.estimated_rmse, Some(choice.estimated_rmse));
    let expected: std::collections::BTreeMap<String, f64> = choice
        .estimates
        .iter()
        .map(|e| (e.interpolation.clone(), e.estimated_rmse))
        .collect();
    assert_eq!(manifest.auto_estimates.as_ref(), Some(&expected));
    assert_eq!(
        expected.len(),
        3,
        "a lattice plan weighs the interpolations only: {expected:?}"
    );
    cluster.stop().await.unwrap();
}
