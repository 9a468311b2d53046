//! A direct writer of half-float RGB scanline EXRs.
//!
//! With `none` and RLE it writes, byte for byte, the file the exr crate
//! writes for the same image (tested against it below); with ZIP the same
//! file except for the zlib streams, which come from libdeflate (level 1)
//! instead of miniz_oxide (level 4): 3–5× the speed for 1–2.4 % more bytes,
//! and deflate was most of the time of writing a BTF (issue 15 §2,
//! docs/results/2026-12-17-streaming-and-codecs.md §1). It has none of the crate's
//! per-pixel closures and intermediate copies: a line is converted to
//! halves with the CPU's vector conversion straight into the block that
//! is compressed. Writing a BTF is 6561 images per archive, so this is
//! on the critical path of `reconstruct` and `export` (issue 15 §2).
//!
//! The layout is OpenEXR's single-part scanline file: magic and version,
//! the header attributes (in the exr crate's order), the chunk offset
//! table, then chunks of `y`, size and data. A block holds its lines one
//! after another, each line the channels in name order (B, G, R). RLE and
//! ZIP first split the block's bytes into even and odd halves and take
//! byte differences (OpenEXR's predictor); a block that does not shrink is
//! stored raw, as OpenEXR and the exr crate do.

use half::f16;
use half::slice::HalfFloatSliceExt;

use crate::codec::{ExrCompression, HALF_MAX};

/// The libdeflate level of ZIP blocks. Measured on 1320 blocks of a
/// reconstructed 128² BTF (per thread; docs/results/2026-12-17-streaming-and-codecs.md §1):
/// level 1 108.7 MB/s for 0.657 of the raw size, level 4 70.8 MB/s for 0.637,
/// and the exr crate's miniz_oxide level 4 21.1 MB/s for 0.642.
const ZIP_LEVEL: i32 = 1;

thread_local! {
    /// One compressor per thread (its tables are ~0.3 MB; images are
    /// encoded in parallel on rayon's threads).
    static DEFLATE: std::cell::RefCell<Option<libdeflater::Compressor>> = const { std::cell::RefCell::new(None) };
}

/// The zlib stream of `data` into `out` (cleared first).
fn deflate_zlib(data: &[u8], out: &mut Vec<u8>) -> Result<(), String> {
    DEFLATE.with(|cell| {
        let mut cell = cell.borrow_mut();
        let compressor = cell.get_or_insert_with(|| {
            libdeflater::Compressor::new(libdeflater::CompressionLvl::new(ZIP_LEVEL).expect("a valid libdeflate level"))
        });
        out.clear();
        out.resize(compressor.zlib_compress_bound(data.len()), 0);
        let n = compressor
            .zlib_compress(data, out)
            .map_err(|e| format!("EXR encoding: deflate failed: {e}"))?;
        out.truncate(n);
        Ok(())
    })
}

impl ExrCompression {
    /// Scanlines per chunk (OpenEXR: 16 for ZIP, 1 for RLE and none).
    pub(crate) fn lines_per_block(self) -> usize {
        match self {
            Self::Zip => 16,
            Self::Rle | Self::None => 1,
        }
    }

    /// The header's compression code.
    fn code(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Rle => 1,
            Self::Zip => 3,
        }
    }
}

fn attribute(out: &mut Vec<u8>, name: &str, kind: &str, value: &[u8]) {
    out.extend_from_slice(name.as_bytes());
    out.push(0);
    out.extend_from_slice(kind.as_bytes());
    out.push(0);
    out.extend_from_slice(&(value.len() as i32).to_le_bytes());
    out.extend_from_slice(value);
}

/// The header (magic, version, attributes, end) of the file `encode_lines`
/// writes: [`crate::exr_read`] recognises the writer's files by it.
pub(crate) fn header(width: usize, height: usize, compression: ExrCompression, chunks: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(400 + chunks * 8);
    out.extend_from_slice(&[0x76, 0x2f, 0x31, 0x01]);
    out.extend_from_slice(&2u32.to_le_bytes());
    attribute(&mut out, "chunkCount", "int", &(chunks as i32).to_le_bytes());
    let mut channels = Vec::with_capacity(55);
    for name in [b'B', b'G', b'R'] {
        channels.extend_from_slice(&[name, 0]);
        channels.extend_from_slice(&1i32.to_le_bytes()); // HALF
        channels.extend_from_slice(&[0, 0, 0, 0]); // pLinear, reserved
        channels.extend_from_slice(&1i32.to_le_bytes()); // x sampling
        channels.extend_from_slice(&1i32.to_le_bytes()); // y sampling
    }
    channels.push(0);
    attribute(&mut out, "channels", "chlist", &channels);
    attribute(&mut out, "compression", "compression", &[compression.code()]);
    attribute(&mut out, "lineOrder", "lineOrder", &[0]);
    let window: Vec<u8> = [0, 0, width as i32 - 1, height as i32 - 1]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    attribute(&mut out, "displayWindow", "box2i", &window);
    attribute(&mut out, "pixelAspectRatio", "float", &1f32.to_le_bytes());
    attribute(&mut out, "screenWindowCenter", "v2f", &[0; 8]);
    attribute(&mut out, "screenWindowWidth", "float", &1f32.to_le_bytes());
    attribute(&mut out, "dataWindow", "box2i", &window);
    attribute(&mut out, "type", "string", b"scanlineimage");
    out.push(0);
    out
}

/// OpenEXR's byte reordering (even bytes, then odd) and predictor, in place.
fn predict(block: &mut [u8], scratch: &mut Vec<u8>) {
    scratch.clear();
    scratch.extend(block.iter().step_by(2));
    scratch.extend(block.iter().skip(1).step_by(2));
    block.copy_from_slice(scratch);
    if let Some(&first) = block.first() {
        let mut previous = first;
        for b in &mut block[1..] {
            let v = *b;
            *b = v.wrapping_sub(previous).wrapping_add(128);
            previous = v;
        }
    }
}

/// OpenEXR's run-length tokens (as the exr crate packs them).
fn rle_tokens(data: &[u8], out: &mut Vec<u8>) {
    const MIN_RUN: usize = 3;
    const MAX_RUN: usize = 127;
    out.clear();
    let (mut start, mut end) = (0usize, 1usize);
    while start < data.len() {
        while end < data.len() && data[start] == data[end] && end - start <= MAX_RUN {
            end += 1;
        }
        if end - start >= MIN_RUN {
            out.push((end - start - 1) as u8);
            out.push(data[start]);
            start = end;
        } else {
            while end < data.len()
                && (end + 1 >= data.len()
                    || data[end] != data[end + 1]
                    || end + 2 >= data.len()
                    || data[end + 1] != data[end + 2])
                && end - start < MAX_RUN
            {
                end += 1;
            }
            out.push((start as i32 - end as i32) as u8);
            out.extend_from_slice(&data[start..end]);
            start = end;
            end += 1;
        }
    }
}

/// An RGB half scanline EXR whose lines `fill(y, line)` provides as halves
/// in file order (`width` B, then G, then R values), each line once and in
/// order: a caller gathers each line from its own layout, with no
/// intermediate image (e.g. a cluster tile, `[pixel][pair][rgb]`).
pub fn encode_lines(
    width: usize,
    height: usize,
    compression: ExrCompression,
    mut fill: impl FnMut(usize, &mut [f16]),
) -> Result<Vec<u8>, String> {
    let lines = compression.lines_per_block();
    // A chunk's size is an i32 in the file, and so are the line numbers.
    let fits = |v: Option<usize>| v.is_some_and(|v| v <= i32::MAX as usize);
    if width == 0
        || height == 0
        || !fits(Some(height))
        || !fits(lines.checked_mul(width).and_then(|b| b.checked_mul(6)))
    {
        return Err(format!("EXR encoding: cannot write a {width}×{height} image"));
    }
    let chunks = height.div_ceil(lines);
    let mut out = header(width, height, compression, chunks);
    let table = out.len();
    out.resize(table + chunks * 8, 0);
    let raw_bound = lines * width * 6;
    // A hint only: a failed reservation grows the buffer as it goes.
    let _ = out.try_reserve(match compression {
        ExrCompression::None => height.saturating_mul(width).saturating_mul(6),
        _ => height.saturating_mul(width).saturating_mul(3),
    });
    let mut line = vec![f16::ZERO; width * 3];
    let (mut block, mut raw, mut scratch, mut packed) = (
        Vec::with_capacity(raw_bound),
        Vec::new(),
        Vec::with_capacity(raw_bound),
        Vec::with_capacity(raw_bound + raw_bound / 64 + 16),
    );
    for c in 0..chunks {
        let y0 = c * lines;
        let y1 = (y0 + lines).min(height);
        if compression == ExrCompression::None {
            // Stored as is: the lines go straight into the file's buffer,
            // not through the block (one copy of every byte fewer).
            let offset = out.len() as u64;
            out[table + c * 8..table + c * 8 + 8].copy_from_slice(&offset.to_le_bytes());
            out.extend_from_slice(&(y0 as i32).to_le_bytes());
            out.extend_from_slice(&(((y1 - y0) * width * 6) as i32).to_le_bytes());
            for y in y0..y1 {
                fill(y, &mut line);
                push_line_bytes(&mut out, &line);
            }
            continue;
        }
        block.clear();
        for y in y0..y1 {
            fill(y, &mut line);
            push_line_bytes(&mut block, &line);
        }
        let offset = out.len() as u64;
        out[table + c * 8..table + c * 8 + 8].copy_from_slice(&offset.to_le_bytes());
        out.extend_from_slice(&(y0 as i32).to_le_bytes());
        let data: &[u8] = match compression {
            ExrCompression::None => unreachable!("uncompressed chunks are stored above"),
            ExrCompression::Rle | ExrCompression::Zip => {
                // Kept for a block that does not shrink (stored raw).
                raw.clear();
                raw.extend_from_slice(&block);
                predict(&mut block, &mut scratch);
                if compression == ExrCompression::Rle {
                    rle_tokens(&block, &mut packed);
                } else {
                    deflate_zlib(&block, &mut packed)?;
                }
                if packed.len() < raw.len() {
                    &packed
                } else {
                    &raw
                }
            }
        };
        out.extend_from_slice(&(data.len() as i32).to_le_bytes());
        out.extend_from_slice(data);
    }
    Ok(out)
}

/// Appends a line's halves as little-endian bytes, by fixed-size chunks,
/// which compiles to a copy (a `flat_map` extend was 10–16 % of a cluster
/// run's profile).
fn push_line_bytes(buf: &mut Vec<u8>, line: &[f16]) {
    let start = buf.len();
    buf.resize(start + line.len() * 2, 0);
    for (dst, h) in buf[start..].chunks_exact_mut(2).zip(line) {
        dst.copy_from_slice(&h.to_bits().to_le_bytes());
    }
}

/// A value as the writer stores it (NaN → 0, beyond ±65504 → ±65504) and
/// whether that changed it.
#[inline]
fn as_written(v: f32) -> (f32, bool) {
    let c = if v.is_nan() { 0.0 } else { v.clamp(-HALF_MAX, HALF_MAX) };
    (c, c != v) // NaN != anything
}

/// One line of B, G, R halves from `width` interleaved RGB pixels that lie
/// `stride` values apart starting at `first`, as the writer stores them
/// (NaN → 0, beyond ±65504 → ±65504, `codec::as_written_half`); returns how
/// many values were clamped. One pass reads each pixel's three values
/// together (they share a cache line), then one vector conversion.
/// `staging` holds at least `3 × width` values, `out` exactly that many.
pub fn strided_rgb_line_into(
    values: &[f32],
    first: usize,
    stride: usize,
    width: usize,
    staging: &mut [f32],
    out: &mut [f16],
) -> usize {
    let (b, gr) = staging[..3 * width].split_at_mut(width);
    let (g, r) = gr.split_at_mut(width);
    let mut clamped = 0usize;
    for x in 0..width {
        let px = &values[first + x * stride..first + x * stride + 3];
        let (vr, cr) = as_written(px[0]);
        let (vg, cg) = as_written(px[1]);
        let (vb, cb) = as_written(px[2]);
        (r[x], g[x], b[x]) = (vr, vg, vb);
        clamped += usize::from(cr) + usize::from(cg) + usize::from(cb);
    }
    out.convert_from_f32_slice(&staging[..3 * width]);
    clamped
}

/// An RGB half EXR of row-major interleaved `f32` values; returns the bytes
/// and how many values were clamped.
pub fn encode_rgb_f32(
    width: usize,
    height: usize,
    data: &[f32],
    compression: ExrCompression,
) -> Result<(Vec<u8>, usize), String> {
    if Some(data.len()) != width.checked_mul(height).and_then(|p| p.checked_mul(3)) {
        return Err(format!(
            "EXR encoding: {} values for a {width}×{height} RGB image",
            data.len()
        ));
    }
    let mut staging = vec![0f32; width * 3];
    let mut clamped = 0usize;
    let bytes = encode_lines(width, height, compression, |y, line| {
        // One pass de-interleaves and clamps into B, G, R runs (three
        // strided passes cost 13 % of a streamed reconstruction), then one
        // vector conversion to halves.
        clamped += strided_rgb_line_into(data, y * width * 3, 3, width, &mut staging, line);
    })?;
    Ok((bytes, clamped))
}

/// An RGB half EXR of row-major interleaved halves.
pub fn encode_rgb_halves(
    width: usize,
    height: usize,
    halves: &[f16],
    compression: ExrCompression,
) -> Result<Vec<u8>, String> {
    if Some(halves.len()) != width.checked_mul(height).and_then(|p| p.checked_mul(3)) {
        return Err(format!(
            "EXR encoding: {} values for a {width}×{height} RGB image",
            halves.len()
        ));
    }
    encode_lines(width, height, compression, |y, line| {
        let row = &halves[y * width * 3..(y + 1) * width * 3];
        for (k, c) in [2usize, 1, 0].into_iter().enumerate() {
            for (d, s) in line[k * width..(k + 1) * width]
                .iter_mut()
                .zip(row.iter().skip(c).step_by(3))
            {
                *d = *s;
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use exr::prelude::*;

    /// The exr crate's file for the same halves: the reference.
    fn exr_crate(width: usize, height: usize, halves: &[f16], compression: ExrCompression) -> Vec<u8> {
        let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
            let i = (pos.y() * width + pos.x()) * 3;
            (halves[i], halves[i + 1], halves[i + 2])
        });
        let layer = Layer::new(
            (width, height),
            LayerAttributes::default(),
            Encoding {
                compression: compression.exr(),
                blocks: Blocks::ScanLines,
                line_order: LineOrder::Increasing,
            },
            channels,
        );
        let mut out = std::io::Cursor::new(Vec::new());
        Image::from_layer(layer)
            .write()
            .non_parallel()
            .to_buffered(&mut out)
            .unwrap();
        out.into_inner()
    }

    fn image(width: usize, height: usize, kind: u32) -> Vec<f32> {
        (0..width * height * 3)
            .map(|i| match kind {
                // smooth, compressible
                0 => ((i / 3) % width) as f32 / width as f32 + (i % 3) as f32 * 0.25,
                // noise: RLE and ZIP blocks that do not shrink are stored raw
                1 => {
                    let x = (i as u32).wrapping_mul(2_654_435_761).rotate_left(13);
                    (x % 100_000) as f32 / 997.0
                }
                // flat: long runs
                _ => 0.5,
            })
            .collect()
    }

    #[test]
    fn files_equal_the_exr_crates_byte_for_byte_but_for_the_zlib_streams() {
        for &(w, h) in &[(1, 1), (7, 5), (64, 33), (3, 17), (128, 16), (20, 300)] {
            for kind in 0..3 {
                let data = image(w, h, kind);
                let halves: Vec<f16> = data.iter().map(|&v| f16::from_f32(v)).collect();
                for c in [ExrCompression::None, ExrCompression::Rle, ExrCompression::Zip] {
                    let reference = exr_crate(w, h, &halves, c);
                    let (direct, clamped) = encode_rgb_f32(w, h, &data, c).unwrap();
                    assert_eq!(clamped, 0);
                    assert!(encode_rgb_halves(w, h, &halves, c).unwrap() == direct);
                    if c != ExrCompression::Zip {
                        assert!(
                            direct == reference,
                            "{w}×{h} kind {kind} {c}: differs from the exr crate"
                        );
                        continue;
                    }
                    // ZIP: the same header and offset table size, and the
                    // same values decoded (only the zlib streams differ).
                    let header = super::header(w, h, c, h.div_ceil(16)).len();
                    assert_eq!(direct[..header], reference[..header], "{w}×{h} kind {kind}: header");
                    // Both through the exr crate's own inflater (decode_exr
                    // would take the direct reader for both).
                    let crate_decode = crate::exr_read::tests::by_the_crate;
                    assert_eq!(crate_decode(&reference), crate_decode(&direct));
                    let back = crate::codec::decode_exr(&direct).unwrap(); // the direct reader
                    for (v, b) in halves.iter().zip(&back.data) {
                        assert_eq!(v.to_f32(), *b);
                    }
                }
            }
        }
    }

    #[test]
    fn clamps_are_counted_once_and_decode_as_written() {
        let mut data = image(9, 20, 1);
        data[0] = f32::NAN;
        data[4] = 1e9;
        data[50] = -70000.0;
        data[51] = f32::INFINITY;
        for c in [ExrCompression::None, ExrCompression::Rle, ExrCompression::Zip] {
            let (bytes, clamped) = encode_rgb_f32(9, 20, &data, c).unwrap();
            assert_eq!(clamped, 4, "{c}");
            let back = crate::codec::decode_exr(&bytes).unwrap();
            for (a, b) in data.iter().zip(&back.data) {
                assert_eq!(crate::codec::as_written_half(*a), *b);
            }
        }
    }

    #[test]
    fn wrong_sizes_are_errors() {
        assert!(encode_rgb_f32(0, 4, &[], ExrCompression::Zip).is_err());
        assert!(encode_rgb_f32(2, 2, &[0.0; 5], ExrCompression::Zip).is_err());
        assert!(encode_rgb_halves(2, 2, &[f16::ZERO; 3], ExrCompression::None).is_err());
    }
}
