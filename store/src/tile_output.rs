//! A tile's reconstruction as one half-float EXR (see
//! [`crate::manifest::TILE_ENCODING`] for the arrangement).

use btfio::codec::decode_exr;
use btfio::exr_write::{encode_lines, halves_into};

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
    // Each EXR line (one row of one pair) is gathered from the pixel-major
    // values straight into halves: no reordered copy of the tile (a 64 px
    // tile of 6561 pairs is 320 MB in f32). Consecutive pairs of a pixel
    // share cache lines, so the gather reads the tile about once.
    let mut clamped = 0usize;
    let mut staging = Vec::with_capacity(width);
    let bytes = encode_lines(width, height * n_pairs, compression, |line_y, line| {
        let (t, r) = (line_y / height, line_y % height);
        for (k, c) in [2usize, 1, 0].into_iter().enumerate() {
            clamped += halves_into(
                (0..width).map(|x| values[((r * width + x) * n_pairs + t) * 3 + c]),
                &mut staging,
                &mut line[k * width..(k + 1) * width],
            );
        }
    })
    .map_err(|message| StoreError::Corrupt {
        key: "(tile being encoded)".into(),
        message,
    })?;
    Ok((bytes, clamped))
}

/// Decodes a tile EXR to pair-major values (`[pair][y][x][rgb]`), checking
/// its size against the manifest's tile.
pub fn decode(bytes: &[u8], key: &str, width: usize, height: usize, n_pairs: usize) -> Result<Vec<f32>> {
    let corrupt = |message: String| StoreError::Corrupt {
        key: key.into(),
        message,
    };
    let (w, h) = btfio::codec::exr_size(bytes).map_err(corrupt)?;
    if (w, h) != (width, height * n_pairs) {
        return Err(corrupt(format!(
            "EXR of {w}×{h} px, expected {width}×{} ({n_pairs} pairs of {width}×{height})",
            height * n_pairs
        )));
    }
    Ok(decode_exr(bytes).map_err(corrupt)?.data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_through_half() {
        let (w, h, np) = (3, 2, 4);
        let values: Vec<f32> = (0..w * h * np * 3).map(|i| (i as f32) * 0.25).collect();
        for c in TileCompression::NAMES {
            let (bytes, _) = encode(&values, w, h, np, c.parse::<TileCompression>().unwrap()).unwrap();
            assert_eq!(
                decode(&bytes, "k", w, h, np).unwrap(),
                decode(&bytes, "k", w, h, np).unwrap()
            );
        }
        let (bytes, clamped) = encode(&values, w, h, np, TileCompression::Zip).unwrap();
        assert_eq!(clamped, 0);
        let back = decode(&bytes, "tiles/r0_c0.exr", w, h, np).unwrap();
        for p in 0..w * h {
            for t in 0..np {
                for c in 0..3 {
                    assert_eq!(back[(t * w * h + p) * 3 + c], values[(p * np + t) * 3 + c]);
                }
            }
        }
        let e = decode(&bytes, "tiles/r0_c0.exr", w, h, np + 1).unwrap_err().to_string();
        assert!(e.contains("tiles/r0_c0.exr"), "{e}");
        assert!(decode(b"nope", "k", w, h, np).is_err());
    }
}
