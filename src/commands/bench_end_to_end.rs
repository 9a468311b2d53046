//! `btf bench --end-to-end`: every step a lab runs on an archive (plan,
//! reconstruct in one process and with embedded workers, export), each as
//! its own `btf` process that reports its own peak RSS, beside the time
//! this disk takes to write the same output bytes (measured in the same
//! run: a plain write of that many bytes, then fsync; each step's time
//! includes the fsync of its output likewise).
//!
//! It answers issue 15's question "how far from the I/O limit, in how
//! much memory" with one command; tests/bench/bounded_memory.sh was its
//! shell forerunner.

use std::ffi::OsString;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde_json::json;

use crate::cli::BenchArgs;

/// One measured step.
struct Step {
    name: String,
    seconds: f64,
    /// Peak resident set of the step's process (None where the OS does not say).
    peak_rss: Option<u64>,
    /// Bytes the step wrote (its output).
    bytes_written: u64,
    /// Pixels of the output BTF (each with every pair and channel), for px/s.
    pixels: Option<usize>,
    /// Seconds this disk took to write `bytes_written` (same run).
    disk_seconds: Option<f64>,
}

impl Step {
    fn json(&self) -> serde_json::Value {
        json!({
            "step": self.name,
            "seconds": self.seconds,
            "peak_rss_bytes": self.peak_rss,
            "bytes_written": self.bytes_written,
            "pixels_per_s": self.pixels.map(|p| p as f64 / self.seconds.max(1e-9)),
            "write_mb_per_s": self.bytes_written as f64 / 1e6 / self.seconds.max(1e-9),
            "disk_write_seconds": self.disk_seconds,
            "times_disk_write": self.disk_seconds.map(|d| self.seconds / d.max(1e-9)),
        })
    }
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let exe = std::env::current_exe().context("finding the btf executable to run the steps")?;
    let work = args
        .workdir
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("target/bench-end-to-end-{}", args.material.size)));
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let compressions: Vec<String> = args
        .compressions
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect();
    if compressions.is_empty() {
        bail!("--compressions: give at least one (e.g. zip,none)");
    }
    for c in &compressions {
        c.parse::<btfio::codec::ExrCompression>()
            .map_err(|e| anyhow::anyhow!("--compressions {c:?}: {e}"))?;
    }
    let mut steps = Vec::new();

    let input = match &args.input {
        Some(p) => p.clone(),
        None => {
            let p = work.join("input.zip");
            let mut a: Vec<OsString> = vec!["synth".into(), "--output".into(), p.clone().into()];
            a.extend(material_args(args));
            let s = run_step(&exe, &work, "synth (the input)", &a, &p)?;
            steps.push(s);
            p
        }
    };
    let archive = btfio::BtfArchive::open(&input, None).with_context(|| format!("opening {}", input.display()))?;
    let (w, h) = archive.image_size();
    let n = archive.layout().len();
    drop(archive);
    let pixels = w * h;
    eprintln!(
        "bench --end-to-end: {} ({w}×{h} px, {} pairs) in {}",
        input.display(),
        n * n,
        work.display()
    );

    let plan = work.join("plan.json");
    let s = run_step(
        &exe,
        &work,
        "plan --input",
        &[
            "plan".into(),
            "--input".into(),
            input.clone().into(),
            "-o".into(),
            plan.clone().into(),
        ],
        &plan,
    )?;
    steps.push(s);

    let mut identical = Vec::new();
    for c in &compressions {
        let single = work.join(format!("single-{c}.zip"));
        let workers_out = work.join(format!("workers-{c}.zip"));
        let exported = work.join(format!("export-{c}.zip"));
        let store = work.join(format!("store-{c}"));
        for p in [&single, &workers_out, &exported] {
            let _ = std::fs::remove_file(p);
        }
        let _ = std::fs::remove_dir_all(&store);
        let common = |out: &Path| -> Vec<OsString> {
            vec![
                "reconstruct".into(),
                "--input".into(),
                input.clone().into(),
                "--plan".into(),
                plan.clone().into(),
                "--output".into(),
                out.into(),
                "--no-estimate".into(),
                // The I/O path at a fixed interpolation: auto (the default)
                // adds its choice on the 64² px estimate crop, a fixed cost.
                "--interpolation".into(),
                "cubic-local".into(),
                "--compression".into(),
                c.into(),
            ]
        };
        let mut s = run_step(
            &exe,
            &work,
            &format!("reconstruct, one process ({c})"),
            &common(&single),
            &single,
        )?;
        s.pixels = Some(pixels);
        let bytes = s.bytes_written;
        let disk = disk_write_seconds(&work, bytes)?;
        s.disk_seconds = Some(disk);
        steps.push(s);

        let mut a = common(&workers_out);
        a.extend([
            "--workers".into(),
            args.workers.to_string().into(),
            "--store".into(),
            store.clone().into(),
        ]);
        let mut s = run_step(
            &exe,
            &work,
            &format!("reconstruct --workers {} ({c})", args.workers),
            &a,
            &workers_out,
        )?;
        s.pixels = Some(pixels);
        s.disk_seconds = Some(disk);
        steps.push(s);

        let mut s = run_step(
            &exe,
            &work,
            &format!("export from the workers' store ({c})"),
            &[
                "export".into(),
                "--from".into(),
                store.clone().into(),
                "--output".into(),
                exported.clone().into(),
                "--compression".into(),
                c.into(),
            ],
            &exported,
        )?;
        s.pixels = Some(pixels);
        s.disk_seconds = Some(disk);
        steps.push(s);
        steps.push(Step {
            name: format!("disk write of the same bytes ({c}, fsync)"),
            seconds: disk,
            peak_rss: None,
            bytes_written: bytes,
            pixels: None,
            disk_seconds: Some(disk),
        });
        let same = same_bytes(&single, &workers_out)? && same_bytes(&single, &exported)?;
        identical.push((c.clone(), same));
        if !args.keep {
            for p in [&single, &workers_out, &exported] {
                let _ = std::fs::remove_file(p);
            }
            let _ = std::fs::remove_dir_all(&store);
        }
    }

    print_table(&steps, w, h, n * n);
    for (c, same) in &identical {
        println!(
            "{c}: the three outputs are {}",
            if *same { "byte-identical" } else { "DIFFERENT (a bug)" }
        );
    }
    if args.json {
        println!(
            "{}",
            json!({
                "input": input, "width": w, "height": h, "pairs": n * n, "workers": args.workers,
                "threads": rayon::current_num_threads(),
                "steps": steps.iter().map(Step::json).collect::<Vec<_>>(),
                "identical": identical.iter().map(|(c, s)| json!({"compression": c, "identical": s})).collect::<Vec<_>>(),
            })
        );
    }
    if let Some((c, _)) = identical.iter().find(|(_, s)| !s) {
        bail!("with --compression {c} the single-process, workers and export outputs differ");
    }
    Ok(())
}

/// The synthetic material's options, passed on to `btf synth`.
fn material_args(args: &BenchArgs) -> Vec<OsString> {
    let m = &args.material;
    let mut a: Vec<OsString> = vec![
        "--size".into(),
        m.size.to_string().into(),
        "--seed".into(),
        m.seed.to_string().into(),
        "--material".into(),
        clap::ValueEnum::to_possible_value(&m.material)
            .map(|v| v.get_name().to_string())
            .unwrap_or_else(|| "default".into())
            .into(),
    ];
    for (flag, v) in [
        ("--roughness", m.roughness),
        ("--relief", m.relief),
        ("--anisotropy", m.anisotropy),
    ] {
        if let Some(v) = v {
            a.extend([flag.into(), v.to_string().into()]);
        }
    }
    if let Some(r) = &m.rings {
        a.extend(["--rings".into(), r.into()]);
    }
    a
}

fn file_len(p: &Path) -> Result<u64> {
    Ok(std::fs::metadata(p)
        .with_context(|| format!("the step did not write {}", p.display()))?
        .len())
}

/// Runs `btf <args>` with its stderr in `<work>/<n>.log`; returns its wall
/// time (with the fsync of `output`, as the disk-write limit is timed)
/// and peak RSS. A failure names the step and the end of its log.
fn run_step(exe: &Path, work: &Path, name: &str, args: &[OsString], output: &Path) -> Result<Step> {
    let slug: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    let log = work.join(format!("{}.log", slug.trim_matches('-')));
    let err = std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    eprintln!("  {name} …");
    // Earlier steps' dirty pages are written back first, so that their
    // writeback does not land in this step's time (best effort: `sync`).
    let _ = Command::new("sync").status();
    let t = Instant::now();
    let rss_file = work.join(format!("{}.peak-rss", slug.trim_matches('-')));
    let _ = std::fs::remove_file(&rss_file);
    let status = Command::new(exe)
        .args(args)
        .env(PEAK_RSS_FILE_ENV, &rss_file)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err)
        .status()
        .with_context(|| format!("running {} for {name}", exe.display()))?;
    // The output's bytes on the disk, as the disk-write limit has them
    // (after the status check: a failed step may have written nothing).
    let synced = status.success().then(|| sync_path(output));
    let seconds = t.elapsed().as_secs_f64();
    let peak_rss = std::fs::read_to_string(&rss_file)
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    if !status.success() {
        let mut text = String::new();
        let _ = std::fs::File::open(&log).and_then(|mut f| f.read_to_string(&mut text));
        let tail: Vec<&str> = text.lines().rev().take(8).collect();
        let killed = if status.to_string().contains("SIGKILL") {
            " (killed: out of memory?)"
        } else {
            ""
        };
        bail!(
            "step {name:?} failed ({status}{killed}): btf {}\nlast lines of {}:\n{}",
            args.iter().map(|a| a.to_string_lossy()).collect::<Vec<_>>().join(" "),
            log.display(),
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        );
    }
    synced.transpose()?;
    Ok(Step {
        name: name.to_string(),
        seconds,
        peak_rss,
        bytes_written: file_len(output)?,
        pixels: None,
        disk_seconds: None,
    })
}

/// The environment variable naming the file a `btf` process writes its
/// peak RSS to (bytes, decimal) as it exits: set for each bench step.
pub const PEAK_RSS_FILE_ENV: &str = "BTF_PEAK_RSS_FILE";

/// Called as `btf` exits: with `BTF_PEAK_RSS_FILE` set, writes this
/// process's own peak RSS (Linux `VmHWM`) there. The process reports it
/// itself because what a parent can read (`wait4`'s `ru_maxrss`) also
/// holds the spawning process's high-water mark, which an `exec` carries
/// over.
pub fn write_peak_rss_if_asked() {
    let Some(path) = std::env::var_os(PEAK_RSS_FILE_ENV) else {
        return;
    };
    let hwm_kib = std::fs::read_to_string("/proc/self/status").ok().and_then(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("VmHWM:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    });
    if let Some(kib) = hwm_kib {
        let _ = std::fs::write(path, (kib * 1024).to_string());
    }
}

/// Seconds to write `bytes` to a file in `dir` and fsync it: the disk-write
/// limit the steps are measured against. The bytes are not zeros (a
/// compressing file system would flatter the limit).
fn disk_write_seconds(dir: &Path, bytes: u64) -> Result<f64> {
    let path = dir.join("disk-write-limit.bin");
    let mut block = vec![0u8; 4 << 20];
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    for b in block.chunks_exact_mut(8) {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        b.copy_from_slice(&x.to_le_bytes());
    }
    let t = Instant::now();
    let mut f = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut left = bytes;
    while left > 0 {
        let k = left.min(block.len() as u64) as usize;
        f.write_all(&block[..k])
            .with_context(|| format!("writing {}", path.display()))?;
        left -= k as u64;
    }
    f.sync_all().with_context(|| format!("fsync of {}", path.display()))?;
    let secs = t.elapsed().as_secs_f64();
    drop(f);
    let _ = std::fs::remove_file(&path);
    Ok(secs)
}

/// fsync of a file, or of every file in a folder.
fn sync_path(p: &Path) -> Result<()> {
    if p.is_dir() {
        for e in std::fs::read_dir(p).with_context(|| format!("listing {}", p.display()))? {
            sync_path(&e?.path())?;
        }
        Ok(())
    } else {
        std::fs::File::open(p)
            .and_then(|f| f.sync_all())
            .with_context(|| format!("fsync of {}", p.display()))
    }
}

fn same_bytes(a: &Path, b: &Path) -> Result<bool> {
    if file_len(a)? != file_len(b)? {
        return Ok(false);
    }
    let open = |p: &Path| {
        std::fs::File::open(p)
            .map(|f| std::io::BufReader::with_capacity(1 << 20, f))
            .with_context(|| format!("opening {}", p.display()))
    };
    let (mut ra, mut rb) = (open(a)?, open(b)?);
    let (mut ba, mut bb) = (vec![0u8; 1 << 20], vec![0u8; 1 << 20]);
    loop {
        let k = ra.read(&mut ba)?;
        if k == 0 {
            return Ok(true);
        }
        rb.read_exact(&mut bb[..k])?;
        if ba[..k] != bb[..k] {
            return Ok(false);
        }
    }
}

fn print_table(steps: &[Step], w: usize, h: usize, pairs: usize) {
    println!(
        "end to end: {w}×{h} px × {pairs} pairs, {} threads",
        rayon::current_num_threads()
    );
    println!(
        "{:<44} {:>9} {:>10} {:>10} {:>9} {:>9} {:>8}",
        "step", "seconds", "MB", "px/s", "MB/s", "RSS MiB", "× disk"
    );
    for s in steps {
        let rate = s.bytes_written as f64 / 1e6 / s.seconds.max(1e-9);
        println!(
            "{:<44} {:>9.2} {:>10.1} {:>10} {:>9.1} {:>9} {:>8}",
            s.name,
            s.seconds,
            s.bytes_written as f64 / 1e6,
            s.pixels
                .map(|p| format!("{:.0}", p as f64 / s.seconds.max(1e-9)))
                .unwrap_or_else(|| "-".into()),
            rate,
            s.peak_rss
                .map(|b| format!("{:.0}", b as f64 / (1 << 20) as f64))
                .unwrap_or_else(|| "-".into()),
            s.disk_seconds
                .map(|d| format!("{:.1}", s.seconds / d.max(1e-9)))
                .unwrap_or_else(|| "-".into()),
        );
    }
}
