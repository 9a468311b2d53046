//! Exact order statistics of `f32` values too many to hold: a two-pass
//! radix selection over 65536-bin histograms of each value's total-order
//! key. The first pass finds the bin (high 16 bits) holding the k-th
//! smallest value, the second the low 16 bits within it, so memory is two
//! histograms whatever the count, and the answer is the same value
//! `select_nth_unstable_by(k, f32::total_cmp)` gives on the whole set.
//! Histograms of parts (pairs, tiles) can be built in parallel and merged.

/// Bins of one pass.
pub const BINS: usize = 1 << 16;

/// The key whose unsigned order is `f32::total_cmp`'s order.
pub fn total_order_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// The value of a [`total_order_key`].
pub fn from_total_order_key(k: u32) -> f32 {
    f32::from_bits(if k & 0x8000_0000 != 0 { k & 0x7fff_ffff } else { !k })
}

/// One pass's histogram: over the high halves of the keys, or, once the
/// high half is known, over the low halves of the keys that have it.
#[derive(Debug, Clone)]
pub struct KeyHistogram {
    high: Option<u16>,
    positive_only: bool,
    counts: Vec<u64>,
}

impl KeyHistogram {
    /// An empty histogram of the first pass (`None`) or of the second
    /// (the high half found by the first).
    pub fn new(high: Option<u16>) -> Self {
        Self {
            high,
            positive_only: false,
            counts: vec![0; BINS],
        }
    }

    /// Counts values (only those > 0 if the selection asked for that).
    pub fn add(&mut self, values: impl IntoIterator<Item = f32>) {
        let positive_only = self.positive_only;
        let values = values.into_iter().filter(move |&v| !positive_only || v > 0.0);
        match self.high {
            None => {
                for v in values {
                    self.counts[(total_order_key(v) >> 16) as usize] += 1;
                }
            }
            Some(h) => {
                for v in values {
                    let k = total_order_key(v);
                    if (k >> 16) as u16 == h {
                        self.counts[(k & 0xffff) as usize] += 1;
                    }
                }
            }
        }
    }

    /// Adds another histogram of the same pass.
    pub fn merge(mut self, other: &Self) -> Self {
        debug_assert_eq!(self.high, other.high);
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self
    }

    /// Values counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The bin holding the k-th smallest counted value (0-based) and that
    /// value's rank within the bin, or `None` if fewer than k + 1 were counted.
    pub fn locate(&self, k: u64) -> Option<(u16, u64)> {
        let mut before = 0u64;
        for (bin, &c) in self.counts.iter().enumerate() {
            if k < before + c {
                return Some((bin as u16, k - before));
            }
            before += c;
        }
        None
    }
}

/// The k-th smallest value (0-based, `total_cmp` order) of a set that
/// `pass` can enumerate twice: `pass(histogram)` must add every value to
/// it and return it. `None` if the set has at most k values.
pub fn kth_smallest<E>(k: u64, pass: impl FnMut(KeyHistogram) -> Result<KeyHistogram, E>) -> Result<Option<f32>, E> {
    select(false, |_| k, pass)
}

/// [`kth_smallest`] with k chosen from the number of values `n` (the
/// first pass counts them): e.g. a quantile's rank; with `positive_only`
/// the set is the values > 0 among those added. `None` if `n` is 0 or
/// k ≥ n.
pub fn select<E>(
    positive_only: bool,
    rank: impl FnOnce(u64) -> u64,
    mut pass: impl FnMut(KeyHistogram) -> Result<KeyHistogram, E>,
) -> Result<Option<f32>, E> {
    let fresh = |high| KeyHistogram {
        positive_only,
        ..KeyHistogram::new(high)
    };
    let first = pass(fresh(None))?;
    let n = first.total();
    if n == 0 {
        return Ok(None);
    }
    let Some((high, rank)) = first.locate(rank(n)) else {
        return Ok(None);
    };
    let second = pass(fresh(Some(high)))?;
    // A source whose values changed between the passes (a file rewritten
    // meanwhile) may count the bin differently: take its lowest key rather
    // than fail.
    let low = second.locate(rank).map_or(0, |(low, _)| low);
    Ok(Some(from_total_order_key(((high as u32) << 16) | low as u32)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_order_like_total_cmp() {
        let mut v = vec![-3.5f32, -0.0, 0.0, 1e-30, -1e-30, 2.0, f32::MAX, f32::MIN, 7.25, -7.25];
        let mut keys: Vec<u32> = v.iter().map(|&x| total_order_key(x)).collect();
        keys.sort_unstable();
        v.sort_by(f32::total_cmp);
        let back: Vec<f32> = keys.iter().map(|&k| from_total_order_key(k)).collect();
        assert_eq!(
            back.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }

    /// Against a full sort, for every k of a set with ties and signs.
    #[test]
    fn equals_select_nth() {
        let mut state = 12345u64;
        let values: Vec<f32> = (0..2000)
            .map(|i| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let r = ((state >> 33) as f32 / (1u64 << 31) as f32) - 0.3;
                if i % 17 == 0 {
                    0.5
                } else {
                    r * 10.0
                }
            })
            .collect();
        let mut sorted = values.clone();
        sorted.sort_by(f32::total_cmp);
        for k in [0usize, 1, 17, 500, 1000, 1999] {
            // Two parts, merged: how callers build histograms in parallel.
            let got = kth_smallest::<()>(k as u64, |h| {
                let mut a = h.clone();
                a.add(values[..700].iter().copied());
                let mut b = h;
                b.add(values[700..].iter().copied());
                Ok(a.merge(&b))
            })
            .unwrap();
            assert_eq!(got.map(f32::to_bits), Some(sorted[k].to_bits()), "k = {k}");
        }
        assert_eq!(
            kth_smallest::<()>(2000, |mut h| {
                h.add(values.iter().copied());
                Ok(h)
            })
            .unwrap(),
            None
        );
    }
}
