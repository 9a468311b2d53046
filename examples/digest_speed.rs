//! Throughput of the cluster's object digests on this CPU, one thread:
//! BLAKE3 (manifest format version 2 on) against SHA-256 (version 1), on
//! the bytes of a tile EXR-sized buffer, best of five passes each
//! (docs/results/2026-12-17-cluster-path.md §1).
//!
//!     cargo run --release --example digest_speed [-- MiB]

use std::time::Instant;

fn main() {
    let mib: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(64);
    // Not constant (a digest of zeros is no faster, but this looks like data).
    let data: Vec<u8> = (0..mib << 20)
        .map(|i: usize| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let best = |f: &dyn Fn(&[u8]) -> String| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f(&data));
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let sha = best(&btfstore::sha256_hex);
    let b3 = best(&btfstore::blake3_hex);
    let mbs = |s: f64| data.len() as f64 / s / 1e6;
    let sha_ni = std::fs::read_to_string("/proc/cpuinfo")
        .map(|c| c.split_whitespace().any(|w| w == "sha_ni"))
        .unwrap_or(false);
    println!(
        "{mib} MiB, one thread, SHA-NI {}",
        if sha_ni { "present" } else { "absent" }
    );
    println!("SHA-256 {:>8.0} MB/s", mbs(sha));
    println!("BLAKE3  {:>8.0} MB/s  ({:.1}× SHA-256)", mbs(b3), sha / b3);
}
