//! A tile's measured samples as one object, so a worker reads its tile
//! with one GET: a 32-byte little-endian header then `f32` samples,
//! pixel-major (`[pixel][sample][rgb]`, the layout the interpolation
//! operator consumes).
//!
//! ```text
//! 0  magic "BTFTILE1"
//! 8  u32 x, u32 y, u32 width, u32 height   tile rectangle in the image
//! 24 u32 samples                          measured direction pairs
//! 28 u32 channels (3)
//! 32 f32 × width × height × samples × channels
//! ```

use btfio::{Rect, TileSamples};

use crate::error::{Result, StoreError};

const MAGIC: &[u8; 8] = b"BTFTILE1";
const HEADER: usize = 32;

/// Encodes a tile's samples as a tile input object (the layout above).
pub fn encode(samples: &TileSamples) -> Vec<u8> {
    let r = samples.rect;
    let mut out = Vec::with_capacity(HEADER + samples.data.len() * 4);
    out.extend_from_slice(MAGIC);
    for v in [r.x, r.y, r.width, r.height, samples.n_samples, 3] {
        out.extend_from_slice(&(v as u32).to_le_bytes());
    }
    for v in &samples.data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Decodes a tile input and checks it is the one expected (`rect`,
/// `n_samples`); every value must be finite (small negative values are
/// legitimate: SVD-compressed archives ring around zero).
pub fn decode(bytes: &[u8], key: &str, rect: Rect, n_samples: usize) -> Result<TileSamples> {
    let corrupt = |message: String| StoreError::Corrupt {
        key: key.into(),
        message,
    };
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return Err(corrupt(
            "not a tile input (bad magic or shorter than its header)".into(),
        ));
    }
    let field = |i: usize| u32::from_le_bytes(bytes[8 + 4 * i..12 + 4 * i].try_into().expect("4 bytes")) as usize;
    let (x, y, w, h, ns, ch) = (field(0), field(1), field(2), field(3), field(4), field(5));
    let found = Rect {
        x,
        y,
        width: w,
        height: h,
    };
    if found != rect || ns != n_samples || ch != 3 {
        return Err(corrupt(format!(
            "holds tile {found} with {ns} samples × {ch} channels, expected {rect} with {n_samples} × 3"
        )));
    }
    // Sizes come from the expected tile, not only from the header: nothing
    // is allocated beyond what the task allows.
    let n = rect.pixels() * n_samples * 3;
    if bytes.len() != HEADER + n * 4 {
        return Err(corrupt(format!(
            "{} bytes, expected {} for {} values",
            bytes.len(),
            HEADER + n * 4,
            n
        )));
    }
    let mut data = Vec::with_capacity(n);
    for (i, c) in bytes[HEADER..].chunks_exact(4).enumerate() {
        let v = f32::from_le_bytes(c.try_into().expect("4 bytes"));
        if !v.is_finite() {
            let (pixel, rest) = (i / (n_samples * 3), i % (n_samples * 3));
            return Err(corrupt(format!(
                "value {v} at tile pixel {pixel} (x {}, y {}), sample {}",
                x + pixel % w,
                y + pixel / w,
                rest / 3
            )));
        }
        data.push(v);
    }
    Ok(TileSamples { rect, n_samples, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> TileSamples {
        let rect = Rect {
            x: 4,
            y: 8,
            width: 3,
            height: 2,
        };
        let data = (0..rect.pixels() * 5 * 3).map(|i| i as f32 * 0.5).collect();
        TileSamples {
            rect,
            n_samples: 5,
            data,
        }
    }

    #[test]
    fn round_trip() {
        let s = sample();
        let bytes = encode(&s);
        assert_eq!(decode(&bytes, "k", s.rect, 5).unwrap(), s);
    }

    #[test]
    fn wrong_tile_truncation_and_bad_values_are_named() {
        let s = sample();
        let bytes = encode(&s);
        let other = Rect { x: 0, ..s.rect };
        assert!(decode(&bytes, "input/r0_c0.tile", other, 5)
            .unwrap_err()
            .to_string()
            .contains("input/r0_c0.tile"));
        assert!(decode(&bytes[..bytes.len() - 1], "k", s.rect, 5).is_err());
        assert!(decode(b"garbage", "k", s.rect, 5).is_err());
        let mut nan = bytes.clone();
        nan[HEADER + 4 * 7..HEADER + 4 * 8].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = decode(&nan, "k", s.rect, 5).unwrap_err().to_string();
        assert!(e.contains("sample 2") && e.contains("x 4, y 8"), "{e}");
    }
}
