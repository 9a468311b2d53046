//! Deflate speed and size on the blocks of a ZIP EXR, for the choice of
//! the writer's compressor and level (docs/results/2026-12-17-streaming-and-codecs.md §1):
//! every `--every`-th pair image of an archive is cut into OpenEXR ZIP
//! blocks (16 lines of half B, G, R; bytes split even/odd and
//! delta-predicted, as `btfio::exr_write` does), and each block is
//! deflated on one thread by the exr crate's miniz_oxide and by libdeflate
//! at several levels.
//!
//!     cargo run --release --example zip_deflate -- ARCHIVE [--every 40]

use std::time::Instant;

use anyhow::{Context, Result};
use btfio::BtfArchive;
use half::f16;

/// OpenEXR's byte reordering and predictor (as `btfio::exr_write`).
fn predict(block: &mut [u8]) {
    let mut s: Vec<u8> = block.iter().step_by(2).copied().collect();
    s.extend(block.iter().skip(1).step_by(2));
    block.copy_from_slice(&s);
    let mut previous = block[0];
    for b in &mut block[1..] {
        let v = *b;
        *b = v.wrapping_sub(previous).wrapping_add(128);
        previous = v;
    }
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let path = args.next().context("usage: zip_deflate ARCHIVE [--every N]")?;
    let mut every = 40usize;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--every" => every = args.next().context("--every needs a value")?.parse()?,
            o => anyhow::bail!("unknown argument {o:?}"),
        }
    }
    let archive = BtfArchive::open(&path, None)?;
    let n = archive.layout().len();
    let mut blocks: Vec<Vec<u8>> = Vec::new();
    for i in (0..n * n).step_by(every.max(1)) {
        let img = archive.read_image(i % n, i / n)?;
        let w = img.width;
        for y0 in (0..img.height).step_by(16) {
            let mut block = Vec::new();
            for y in y0..(y0 + 16).min(img.height) {
                for c in [2usize, 1, 0] {
                    for x in 0..w {
                        block.extend(f16::from_f32(img.data[(y * w + x) * 3 + c]).to_bits().to_le_bytes());
                    }
                }
            }
            predict(&mut block);
            blocks.push(block);
        }
    }
    let raw: usize = blocks.iter().map(Vec::len).sum();
    println!(
        "{path}: {} images, {} blocks, {:.1} MB of predicted halves",
        (n * n).div_ceil(every.max(1)),
        blocks.len(),
        raw as f64 / 1e6
    );
    println!("| compressor | MB/s (one thread) | size / raw |\n|---|---|---|");
    let run = |name: String, f: &mut dyn FnMut(&[u8]) -> usize| {
        let t = Instant::now();
        // A block that does not shrink is stored raw, as the writer does.
        let packed: usize = blocks.iter().map(|b| f(b).min(b.len())).sum();
        let s = t.elapsed().as_secs_f64();
        println!(
            "| {name} | {:.1} | {:.3} |",
            raw as f64 / 1e6 / s,
            packed as f64 / raw as f64
        );
    };
    for level in [1u8, 4] {
        run(format!("miniz_oxide {level}"), &mut |b| {
            miniz_oxide::deflate::compress_to_vec_zlib(b, level).len()
        });
    }
    for level in [1i32, 2, 4, 6] {
        let mut c = libdeflater::Compressor::new(libdeflater::CompressionLvl::new(level).expect("level"));
        let mut out = Vec::new();
        run(format!("libdeflate {level}"), &mut |b| {
            out.resize(c.zlib_compress_bound(b.len()), 0);
            c.zlib_compress(b, &mut out).expect("deflate")
        });
    }
    Ok(())
}
