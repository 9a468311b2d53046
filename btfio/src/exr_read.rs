//! A direct reader of the files [`crate::exr_write`] writes.
//!
//! Reading the planned images, the cluster's tiles and its export decode
//! thousands of EXRs that this project wrote itself: half-float B, G, R
//! scanlines, uncompressed, RLE or ZIP. The exr crate decodes them through a
//! per-pixel closure; this reader checks that a file's header is exactly the
//! one the writer makes for its size and compression (regenerated and
//! compared byte for byte), then inflates each chunk with libdeflate and
//! converts whole lines to `f32` with the CPU's vector conversion. Any other
//! file, and any chunk that is not exactly as the writer makes it, goes to
//! the exr crate ([`crate::codec::decode_exr`] falls back), so errors and
//! other layouts are reported as before. Values are the crate's bit for bit
//! (tested on every compression, odd sizes, raw-stored blocks).

use half::f16;
use half::slice::HalfFloatSliceExt;

use crate::codec::{ExrCompression, RgbImage};

fn read_i32(bytes: &[u8], at: usize) -> Option<i32> {
    Some(i32::from_le_bytes(bytes.get(at..at.checked_add(4)?)?.try_into().ok()?))
}

fn read_u64(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at.checked_add(8)?)?.try_into().ok()?))
}

/// The NUL-terminated string at `at` and the position after its NUL.
fn c_str(bytes: &[u8], at: usize) -> Option<(&[u8], usize)> {
    let rest = bytes.get(at..)?;
    let end = rest.iter().take(256).position(|&b| b == 0)?;
    Some((&rest[..end], at + end + 1))
}

/// Size and compression from the header's `compression` and `dataWindow`
/// attributes (a single-part scanline header; anything else is `None`).
fn size_and_compression(bytes: &[u8]) -> Option<(usize, usize, ExrCompression)> {
    if bytes.get(..8)? != [0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0] {
        return None;
    }
    let (mut at, mut compression, mut window) = (8usize, None, None);
    for _ in 0..64 {
        let (name, next) = c_str(bytes, at)?;
        if name.is_empty() {
            break;
        }
        let (_, next) = c_str(bytes, next)?;
        let size = usize::try_from(read_i32(bytes, next)?).ok()?;
        let value = bytes.get(next + 4..next.checked_add(4)?.checked_add(size)?)?;
        match name {
            b"compression" => {
                compression = Some(match value {
                    [0] => ExrCompression::None,
                    [1] => ExrCompression::Rle,
                    [3] => ExrCompression::Zip,
                    _ => return None,
                })
            }
            b"dataWindow" if size == 16 => {
                window = Some([
                    read_i32(value, 0)?,
                    read_i32(value, 4)?,
                    read_i32(value, 8)?,
                    read_i32(value, 12)?,
                ]);
            }
            _ => {}
        }
        at = next + 4 + size;
    }
    let w = window?;
    if w[0] != 0 || w[1] != 0 || w[2] < 0 || w[3] < 0 {
        return None;
    }
    Some((w[2] as usize + 1, w[3] as usize + 1, compression?))
}

/// OpenEXR's predictor and byte reordering undone: `packed` (the
/// predicted, even-then-odd bytes) into `out` (the block's bytes).
fn unpredict(packed: &mut [u8], out: &mut [u8]) {
    let mut previous = 0u8;
    for (i, b) in packed.iter_mut().enumerate() {
        if i > 0 {
            *b = b.wrapping_add(previous).wrapping_sub(128);
        }
        previous = *b;
    }
    let half = packed.len().div_ceil(2);
    let (even, odd) = packed.split_at(half);
    for (i, pair) in out.chunks_mut(2).enumerate() {
        pair[0] = even[i];
        if let (Some(o), Some(&v)) = (pair.get_mut(1), odd.get(i)) {
            *o = v;
        }
    }
}

/// OpenEXR's run-length tokens into exactly `out.len()` bytes, or `None`.
fn unrle(data: &[u8], out: &mut [u8]) -> Option<()> {
    let (mut i, mut o) = (0usize, 0usize);
    while i < data.len() {
        let count = data[i] as i8;
        i += 1;
        if count < 0 {
            let n = (-(count as i32)) as usize;
            out.get_mut(o..o + n)?.copy_from_slice(data.get(i..i + n)?);
            i += n;
            o += n;
        } else {
            let n = count as usize + 1;
            let v = *data.get(i)?;
            out.get_mut(o..o + n)?.fill(v);
            i += 1;
            o += n;
        }
    }
    (o == out.len()).then_some(())
}

/// The image of a file [`crate::exr_write`] wrote, or `None` for any other
/// file or any chunk that is not as it writes them: the file's halves
/// ([`decode_own_halves`]) converted to `f32` in one bulk pass.
pub fn decode_own(bytes: &[u8]) -> Option<RgbImage> {
    let (width, height, halves) = decode_own_halves(bytes)?;
    let mut data = Vec::new();
    data.try_reserve_exact(halves.len()).ok()?;
    data.resize(halves.len(), 0f32);
    halves.convert_to_f32_slice(&mut data);
    Some(RgbImage { width, height, data })
}

/// [`decode_own`] as half floats, `[y][x][rgb]` (what the file holds, with
/// no conversion to `f32`): width, height and the values.
pub fn decode_own_halves(bytes: &[u8]) -> Option<(usize, usize, Vec<f16>)> {
    let (width, height, compression) = size_and_compression(bytes)?;
    crate::codec::check_claim("EXR", width, height, bytes.len()).ok()?;
    let lines = compression.lines_per_block();
    let chunks = height.div_ceil(lines);
    let header = crate::exr_write::header(width, height, compression, chunks);
    if bytes.get(..header.len())? != header.as_slice() {
        return None;
    }
    let table = header.len();
    // Every chunk where the table says, with its own line number and a size
    // it can expand from (deflate at most ~1032:1, RLE 64:1), before any
    // image-sized allocation: a small file cannot make this reader reserve
    // what no chunk could fill.
    let chunk_at = |c: usize| -> Option<(&[u8], usize)> {
        let at = usize::try_from(read_u64(bytes, table + c * 8)?).ok()?;
        let y0 = c * lines;
        if read_i32(bytes, at)? != i32::try_from(y0).ok()? {
            return None;
        }
        let size = usize::try_from(read_i32(bytes, at.checked_add(4)?)?).ok()?;
        let start = at.checked_add(8)?;
        let raw_len = lines.min(height - y0) * width * 6;
        let expands = match compression {
            ExrCompression::None => size == raw_len,
            ExrCompression::Rle => size == raw_len || (size < raw_len && raw_len <= size.saturating_mul(64)),
            ExrCompression::Zip => size == raw_len || (size < raw_len && raw_len <= size.saturating_mul(1032) + 64),
        };
        expands.then_some(())?;
        Some((bytes.get(start..start.checked_add(size)?)?, raw_len))
    };
    for c in 0..chunks {
        chunk_at(c)?;
    }
    // Only now, every chunk checked, the image-sized allocation.
    let values = width.checked_mul(height)?.checked_mul(3)?;
    let mut data = Vec::new();
    data.try_reserve_exact(values).ok()?;
    data.resize(values, f16::ZERO);
    // Only for compressed chunks.
    let (mut raw, mut packed) = (Vec::new(), Vec::new());
    let mut halves = vec![f16::ZERO; width * 3];
    let mut inflater = libdeflater::Decompressor::new();
    for c in 0..chunks {
        let (chunk, raw_len) = chunk_at(c)?;
        let (y0, size) = (c * lines, chunk.len());
        let block: &[u8] = if size == raw_len {
            chunk // stored raw (always so for `none`)
        } else {
            if compression == ExrCompression::None || size > raw_len {
                return None;
            }
            if packed.len() < raw_len {
                packed.resize(raw_len, 0u8);
                raw.resize(raw_len, 0u8);
            }
            let packed = &mut packed[..raw_len];
            if compression == ExrCompression::Zip {
                let n = inflater.zlib_decompress(chunk, packed).ok()?;
                if n != raw_len {
                    return None;
                }
            } else {
                unrle(chunk, packed)?;
            }
            unpredict(packed, &mut raw[..raw_len]);
            &raw[..raw_len]
        };
        for (k, row) in block.chunks_exact(width * 6).enumerate() {
            for (h, b) in halves.iter_mut().zip(row.chunks_exact(2)) {
                *h = f16::from_bits(u16::from_le_bytes([b[0], b[1]]));
            }
            // B, G, R runs into interleaved R, G, B.
            let (bl, gr) = halves.split_at(width);
            let (gl, rl) = gr.split_at(width);
            let y = y0 + k;
            for (x, px) in data[y * width * 3..(y + 1) * width * 3].chunks_exact_mut(3).enumerate() {
                px.copy_from_slice(&[rl[x], gl[x], bl[x]]);
            }
        }
    }
    Some((width, height, data))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::exr_write::encode_rgb_f32;

    /// The exr crate's decode (the fallback) of the same bytes.
    pub(crate) fn by_the_crate(bytes: &[u8]) -> Vec<f32> {
        crate::codec::decode_exr_by_the_crate(bytes).unwrap().data
    }

    #[test]
    fn own_files_decode_as_the_exr_crate_decodes_them() {
        for &(w, h) in &[(1, 1), (7, 5), (64, 33), (3, 17), (128, 16), (20, 300)] {
            for kind in 0..4 {
                let data: Vec<f32> = (0..w * h * 3)
                    .map(|i| match kind {
                        0 => ((i / 3) % w) as f32 / w as f32 + (i % 3) as f32 * 0.25,
                        // noise: blocks that do not shrink are stored raw
                        1 => ((i as u32).wrapping_mul(2_654_435_761).rotate_left(13) % 100_000) as f32 / 997.0,
                        2 => 0.5,
                        // specials: infinities, NaN (written as 0), negatives, subnormals
                        _ => [f32::INFINITY, -3.5, 1e-7, f32::NAN, 65504.0, 0.0][i % 6],
                    })
                    .collect();
                for c in [ExrCompression::None, ExrCompression::Rle, ExrCompression::Zip] {
                    let (bytes, _) = encode_rgb_f32(w, h, &data, c).unwrap();
                    let own = decode_own(&bytes).unwrap_or_else(|| panic!("{w}×{h} kind {kind} {c}: not read"));
                    assert_eq!((own.width, own.height), (w, h));
                    let theirs = by_the_crate(&bytes);
                    let (hw, hh, halves) = decode_own_halves(&bytes).unwrap();
                    assert_eq!((hw, hh), (w, h));
                    assert!(
                        halves
                            .iter()
                            .zip(&theirs)
                            .all(|(a, b)| a.to_f32().to_bits() == b.to_bits()),
                        "{w}×{h} kind {kind} {c}: halves"
                    );
                    assert!(
                        own.data.iter().zip(&theirs).all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{w}×{h} kind {kind} {c}"
                    );
                }
            }
        }
    }

    #[test]
    fn other_or_damaged_files_are_left_to_the_exr_crate() {
        let data: Vec<f32> = (0..64 * 33 * 3).map(|i| (i % 97) as f32 / 13.0).collect();
        let (good, _) = encode_rgb_f32(64, 33, &data, ExrCompression::Zip).unwrap();
        assert!(decode_own(&good).is_some());
        // Every truncation, and a flipped byte anywhere, is either read as
        // the crate reads it or left to it; never a panic.
        for cut in (0..good.len()).step_by(97) {
            assert!(decode_own(&good[..cut]).is_none(), "cut at {cut}");
        }
        for at in (0..good.len()).step_by(31) {
            let mut bad = good.clone();
            bad[at] ^= 0x5a;
            if let Some(img) = decode_own(&bad) {
                // A flipped bit in a raw block's data is still a valid file:
                // then it reads as the crate reads it.
                let theirs = by_the_crate(&bad);
                assert!(
                    img.data.iter().zip(&theirs).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "flip at {at}"
                );
            }
        }
        // A file the exr crate wrote with float channels is not ours.
        use exr::prelude::*;
        let mut out = std::io::Cursor::new(Vec::new());
        Image::from_channels(
            (4, 4),
            SpecificChannels::rgb(|_: Vec2<usize>| (0.5f32, 0.25f32, 1.0f32)),
        )
        .write()
        .to_buffered(&mut out)
        .unwrap();
        assert!(decode_own(&out.into_inner()).is_none());
    }
}
