//! The low-rank product of a basis reconstruction, `out = coef · Uᵀ`, as
//! a register-tiled kernel (issue 19 §5: ≥ 50 k px/s at rank 64).
//!
//! `U` (targets × rank) is packed once per operator into chunks of
//! [`CHUNK`] targets, each `rank × CHUNK` (a chunk is 16 KB at rank 64 and
//! stays in L1 while every column of a pixel block passes over it). A tile
//! is [`CHUNK`] targets × [`COLS`] columns (a column is one pixel's channel):
//! per rank step it loads the chunk's row once and broadcasts six
//! coefficients, so the FMAs outnumber the loads 24 to 10 with AVX-512 (the
//! general `sgemm` of `matrixmultiply` ran at a third of the FMA peak here,
//! on a 16-pixel block with the channel-interleaved output as a strided `C`).
//! The tile's sums go to a small buffer and are then written into the
//! channel-interleaved output. AVX-512 and AVX2+FMA are chosen at run time;
//! elsewhere a plain loop does the same sums.
//!
//! Sums run over the rank in order, one FMA per term, so each output value
//! is the same on every path that uses FMA; the plain loop rounds each
//! product (it is only taken where neither instruction set is present).

/// Targets per packed chunk of `U`.
pub const CHUNK: usize = 64;
/// Columns (pixel channels) per tile.
pub const COLS: usize = 6;

/// `U` (targets × rank, row-major) packed as chunks of [`CHUNK`] targets,
/// each rank-major (`chunk · rank · CHUNK + k · CHUNK + t`); the last chunk
/// is padded with zeros.
pub fn pack(u: &[f32], n_targets: usize, rank: usize) -> Vec<f32> {
    let chunks = n_targets.div_ceil(CHUNK);
    let mut packed = vec![0f32; chunks * rank * CHUNK];
    for t in 0..n_targets {
        let (c, o) = (t / CHUNK, t % CHUNK);
        for k in 0..rank {
            packed[(c * rank + k) * CHUNK + o] = u[t * rank + k];
        }
    }
    packed
}

/// Writes `Σ_k coef[p · ch + c][k] · U[t][k]` to `out[(p · n_targets + t) · ch + c]`
/// (pixels × targets × channels, channel-interleaved) for every pixel p,
/// channel c and target t.
///
/// * `packed`: [`pack`] of `U` (`n_targets × rank`);
/// * `coef`: rows × rank row-major, one row per pixel channel (pixel-major),
///   padded with zero rows to a multiple of [`COLS`] (padding rows, those
///   beyond `out`'s pixels, are not written).
///
/// With `add`, the sums are added to `out` instead.
pub fn product(packed: &[f32], n_targets: usize, rank: usize, coef: &[f32], ch: usize, out: &mut [f32], add: bool) {
    let rows = coef.len() / rank.max(1);
    assert!(rank > 0 && ch > 0 && rows.is_multiple_of(COLS) && coef.len() == rows * rank);
    assert!(packed.len() == n_targets.div_ceil(CHUNK) * rank * CHUNK);
    let outs = n_targets * ch;
    assert!(out.len().is_multiple_of(outs.max(1)));
    let valid = out.len() / outs.max(1) * ch;
    assert!(
        valid <= rows,
        "low-rank kernel: fewer coefficient rows than output columns"
    );
    let mut tile = [[0f32; CHUNK]; COLS];
    for (c, chunk) in packed.chunks_exact(rank * CHUNK).enumerate() {
        let (t0, tn) = (c * CHUNK, CHUNK.min(n_targets - c * CHUNK));
        for (g, group) in coef.chunks_exact(COLS * rank).enumerate() {
            if g * COLS >= valid {
                break;
            }
            tile_product(chunk, rank, group, &mut tile);
            if ch == 3 {
                // RGB: a tile is two pixels' three channels; each pixel's 64
                // targets × 3 values are one contiguous run of the output.
                for (q, rgb) in tile.chunks_exact(3).enumerate() {
                    let col = g * COLS + 3 * q;
                    if col >= valid {
                        break;
                    }
                    let base = (col / 3) * outs + t0 * 3;
                    let dst = &mut out[base..base + tn * 3];
                    let sums = rgb[0][..tn].iter().zip(&rgb[1][..tn]).zip(&rgb[2][..tn]);
                    for (d, ((&r, &g), &b)) in dst.chunks_exact_mut(3).zip(sums) {
                        if add {
                            d[0] += r;
                            d[1] += g;
                            d[2] += b;
                        } else {
                            d[0] = r;
                            d[1] = g;
                            d[2] = b;
                        }
                    }
                }
                continue;
            }
            for (j, sums) in tile.iter().enumerate() {
                let col = g * COLS + j;
                if col >= valid {
                    break;
                }
                let (p, cc) = (col / ch, col % ch);
                let dst = &mut out[p * outs + t0 * ch..p * outs + (t0 + tn) * ch];
                for (o, &s) in dst.iter_mut().skip(cc).step_by(ch).zip(&sums[..tn]) {
                    *o = if add { *o + s } else { s };
                }
            }
        }
    }
}

/// One tile: `tile[j][t] = Σ_k group[j · rank + k] · chunk[k · CHUNK + t]`.
fn tile_product(chunk: &[f32], rank: usize, group: &[f32], tile: &mut [[f32; CHUNK]; COLS]) {
    // The vector kernels read exactly these lengths.
    assert!(chunk.len() == rank * CHUNK && group.len() == COLS * rank);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked); the slices' lengths are
            // what the kernel reads (checked by the caller, asserted above).
            unsafe { x86::tile_avx512(chunk, rank, group, tile) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: as above, for AVX2 and FMA.
            unsafe { x86::tile_avx2(chunk, rank, group, tile) };
            return;
        }
    }
    tile_plain(chunk, rank, group, tile);
}

fn tile_plain(chunk: &[f32], rank: usize, group: &[f32], tile: &mut [[f32; CHUNK]; COLS]) {
    for (j, sums) in tile.iter_mut().enumerate() {
        sums.fill(0.0);
        for k in 0..rank {
            let g = group[j * rank + k];
            for (s, &u) in sums.iter_mut().zip(&chunk[k * CHUNK..(k + 1) * CHUNK]) {
                *s = g.mul_add(u, *s);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{CHUNK, COLS};
    use std::arch::x86_64::*;

    /// 64 targets × 6 columns in 24 zmm accumulators.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile_avx512(chunk: &[f32], rank: usize, group: &[f32], tile: &mut [[f32; CHUNK]; COLS]) {
        let (u, g) = (chunk.as_ptr(), group.as_ptr());
        let mut acc = [[_mm512_setzero_ps(); 4]; COLS];
        for k in 0..rank {
            let row = u.add(k * CHUNK);
            let v = [
                _mm512_loadu_ps(row),
                _mm512_loadu_ps(row.add(16)),
                _mm512_loadu_ps(row.add(32)),
                _mm512_loadu_ps(row.add(48)),
            ];
            for (j, a) in acc.iter_mut().enumerate() {
                let b = _mm512_set1_ps(*g.add(j * rank + k));
                for (x, &y) in a.iter_mut().zip(&v) {
                    *x = _mm512_fmadd_ps(y, b, *x);
                }
            }
        }
        for (sums, a) in tile.iter_mut().zip(&acc) {
            for (q, x) in a.iter().enumerate() {
                _mm512_storeu_ps(sums.as_mut_ptr().add(16 * q), *x);
            }
        }
    }

    /// 16 targets × 6 columns in 12 ymm accumulators, four times per chunk.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tile_avx2(chunk: &[f32], rank: usize, group: &[f32], tile: &mut [[f32; CHUNK]; COLS]) {
        let (u, g) = (chunk.as_ptr(), group.as_ptr());
        for q in 0..CHUNK / 16 {
            let mut acc = [[_mm256_setzero_ps(); 2]; COLS];
            for k in 0..rank {
                let row = u.add(k * CHUNK + 16 * q);
                let v = [_mm256_loadu_ps(row), _mm256_loadu_ps(row.add(8))];
                for (j, a) in acc.iter_mut().enumerate() {
                    let b = _mm256_set1_ps(*g.add(j * rank + k));
                    for (x, &y) in a.iter_mut().zip(&v) {
                        *x = _mm256_fmadd_ps(y, b, *x);
                    }
                }
            }
            for (sums, a) in tile.iter_mut().zip(&acc) {
                for (h, x) in a.iter().enumerate() {
                    _mm256_storeu_ps(sums.as_mut_ptr().add(16 * q + 8 * h), *x);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value(i: usize) -> f32 {
        ((i * 2654435761) % 1000) as f32 / 500.0 - 1.0
    }

    #[test]
    fn the_kernel_equals_the_plain_product_on_every_path() {
        // 150 targets (a padded last chunk), rank 5 (odd), 9 columns (3 RGB
        // pixels, or 9 grey ones) padded to 12.
        let (nt, r, cols) = (150, 5, 9);
        let u: Vec<f32> = (0..nt * r).map(value).collect();
        let mut coef: Vec<f32> = (0..cols * r).map(|i| value(i + 7)).collect();
        coef.resize(12 * r, 0.0);
        let packed = pack(&u, nt, r);
        for ch in [1, 3] {
            // Row j is pixel j / ch, channel j % ch of a channel-interleaved output.
            for add in [false, true] {
                let mut out = vec![0.5f32; cols * nt];
                product(&packed, nt, r, &coef, ch, &mut out, add);
                for j in 0..cols {
                    for t in 0..nt {
                        let sum: f64 = (0..r).map(|k| coef[j * r + k] as f64 * u[t * r + k] as f64).sum();
                        let want = if add { 0.5 + sum } else { sum };
                        let got = out[(j / ch) * nt * ch + t * ch + j % ch] as f64;
                        assert!(
                            (got - want).abs() < 1e-5,
                            "{ch} channels, add {add}, column {j}, target {t}: {got} against {want}"
                        );
                    }
                }
            }
        }
        // The plain path gives the same sums as the vector one within rounding.
        let mut a = [[0f32; CHUNK]; COLS];
        let mut b = [[0f32; CHUNK]; COLS];
        tile_product(&packed[..r * CHUNK], r, &coef[..COLS * r], &mut a);
        tile_plain(&packed[..r * CHUNK], r, &coef[..COLS * r], &mut b);
        for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
            assert!((x - y).abs() < 1e-6, "{x} against {y}");
        }
    }
}
