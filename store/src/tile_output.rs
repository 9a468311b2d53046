//! A tile's reconstruction as one half-float EXR (see
//! [`crate::manifest::TILE_ENCODING`] for the arrangement).

use btfio::codec::decode_exr;
use btfio::exr_write::{encode_lines, strided_rgb_line_into};
use half::f16;
use half::slice::HalfFloatSliceExt;

use crate::error::{Result, StoreError};

/// How tile EXRs are compressed: the one EXR compression setting of every
/// writer ([`btfio::codec::ExrCompression`]). Measured on a 16 × 16 px tile
/// of 6561 pairs (docs/results/2026-12-14-cluster.md): RLE encodes 4.7×
/// faster than ZIP for 1.4× the bytes; uncompressed is 2× faster again for
/// 1.1× RLE's bytes. Tiles default to RLE.
pub use btfio::codec::ExrCompression as TileCompression;

/// Encodes the operator's output for a `width × height` tile
/// (`[pixel][pair][rgb]`, pixel-major) as the tile EXR; returns the bytes
/// and how many values were clamped to the half-float range.
pub fn encode(
    values: &[f32],
    width: usize,
    height: usize,
    n_pairs: usize,
    compression: TileCompression,
) -> Result<(Vec<u8>, usize)> {
    let pixels = width * height;
    assert_eq!(values.len(), pixels * n_pairs * 3, "tile output size");
    // The lines (one row of one pair each) come pair by pair, but the
    // values are pixel-major, each pixel's pairs `n_pairs × 12` bytes apart
    // (a page or more). So a block of PAIR_BLOCK pairs is transposed at a
    // time: every pixel's block is one contiguous read (16× fewer pages
    // touched than gathering line by line), into a pair-major buffer of
    // `PAIR_BLOCK × pixels × 3` values that the lines then read in order.
    // No reordered copy of the whole tile (a 64 px tile of 6561 pairs is
    // 320 MB in f32).
    const PAIR_BLOCK: usize = 16;
    let mut clamped = 0usize;
    let mut staging = vec![0f32; 3 * width];
    let mut block = vec![0f32; PAIR_BLOCK.min(n_pairs) * pixels * 3];
    let mut block_start = usize::MAX;
    let bytes = encode_lines(width, height * n_pairs, compression, |line_y, line| {
        let (t, r) = (line_y / height, line_y % height);
        let t0 = t - t % PAIR_BLOCK;
        if t0 != block_start {
            let span = PAIR_BLOCK.min(n_pairs - t0);
            for p in 0..pixels {
                let from = &values[(p * n_pairs + t0) * 3..(p * n_pairs + t0 + span) * 3];
                for (k, px) in from.chunks_exact(3).enumerate() {
                    let at = (k * pixels + p) * 3;
                    block[at..at + 3].copy_from_slice(px);
                }
            }
            block_start = t0;
        }
        let first = ((t - t0) * pixels + r * width) * 3;
        clamped += strided_rgb_line_into(&block, first, 3, width, &mut staging, line);
    })
    .map_err(|message| StoreError::Corrupt {
        key: "(tile being encoded)".into(),
        message,
    })?;
    Ok((bytes, clamped))
}

/// The tile EXR's size against the manifest's tile (`width × height ×
/// n_pairs` lines).
fn check_size(bytes: &[u8], width: usize, height: usize, n_pairs: usize) -> std::result::Result<(), String> {
    let (w, h) = btfio::codec::exr_size(bytes)?;
    if (w, h) != (width, height * n_pairs) {
        return Err(format!(
            "EXR of {w}×{h} px, expected {width}×{} ({n_pairs} pairs of {width}×{height})",
            height * n_pairs
        ));
    }
    Ok(())
}

/// Decodes a tile EXR to pair-major values (`[pair][y][x][rgb]`), checking
/// its size against the manifest's tile.
pub fn decode(bytes: &[u8], key: &str, width: usize, height: usize, n_pairs: usize) -> Result<Vec<f32>> {
    let corrupt = |message: String| StoreError::Corrupt {
        key: key.into(),
        message,
    };
    check_size(bytes, width, height, n_pairs).map_err(corrupt)?;
    Ok(decode_exr(bytes).map_err(corrupt)?.data)
}

/// [`decode`] as half floats (what a tile EXR holds; for assembling on disk
/// without an `f32` copy): files the project wrote are read directly, any
/// other through the exr crate and converted (exactly, for half-float files).
pub fn decode_halves(bytes: &[u8], key: &str, width: usize, height: usize, n_pairs: usize) -> Result<Vec<f16>> {
    let corrupt = |message: String| StoreError::Corrupt {
        key: key.into(),
        message,
    };
    check_size(bytes, width, height, n_pairs).map_err(corrupt)?;
    if let Some((_, _, halves)) = btfio::exr_read::decode_own_halves(bytes) {
        if halves.len() != width * height * n_pairs * 3 {
            return Err(corrupt(format!(
                "{} values decoded for {width}×{height} × {n_pairs} pairs",
                halves.len()
            )));
        }
        return Ok(halves);
    }
    // Not as this project writes tiles: the exr crate reads it (the own
    // reader has just said no).
    let values = btfio::codec::decode_exr_by_the_crate(bytes).map_err(corrupt)?.data;
    let mut halves = vec![f16::ZERO; values.len()];
    halves.convert_from_f32_slice(&values);
    Ok(halves)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_through_half() {
        // 37 pairs: two whole blocks of the encoder's transposition and a
        // partial one; a tile that is not square.
        let (w, h, np) = (5, 3, 37);
        // Multiples of 0.25 below 512: exact in half floats.
        let values: Vec<f32> = (0..w * h * np * 3).map(|i| ((i * 7) % 2000) as f32 * 0.25).collect();
        let mut bytes = Vec::new();
        for c in TileCompression::NAMES {
            let clamped;
            (bytes, clamped) = encode(&values, w, h, np, c.parse::<TileCompression>().unwrap()).unwrap();
            assert_eq!(clamped, 0);
            let back = decode(&bytes, "tiles/r0_c0.exr", w, h, np).unwrap();
            let halves = decode_halves(&bytes, "tiles/r0_c0.exr", w, h, np).unwrap();
            for p in 0..w * h {
                for t in 0..np {
                    for c in 0..3 {
                        let (at, from) = ((t * w * h + p) * 3 + c, (p * np + t) * 3 + c);
                        assert_eq!(back[at], values[from], "pixel {p} pair {t} channel {c}");
                        assert_eq!(halves[at].to_f32(), values[from], "pixel {p} pair {t} channel {c}");
                    }
                }
            }
        }
        let e = decode_halves(&bytes, "tiles/r0_c0.exr", w, h, np + 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("tiles/r0_c0.exr"), "{e}");
        let e = decode(&bytes, "tiles/r0_c0.exr", w, h, np + 1).unwrap_err().to_string();
        assert!(e.contains("tiles/r0_c0.exr"), "{e}");
        assert!(decode(b"nope", "k", w, h, np).is_err());
    }
}
