//! Display colour: the sRGB transfer curve and the exposure rule, written
//! once for every crate (the JPEG codec, the colour metrics, the planner's
//! 8-bit scale, the renders).

/// The sRGB transfer curve of IEC 61966-2-1, in one precision: the f32
/// pair is the JPEG decoder's (computed in f32 so that decoded values do
/// not depend on which crate asks), the f64 pair the metrics'.
macro_rules! srgb_curve {
    ($t:ty, $decode:ident, $encode:ident) => {
        /// The sRGB electro-optical transfer function (IEC 61966-2-1): an
        /// encoded value in [0, 1] to linear light.
        pub fn $decode(c: $t) -> $t {
            if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
        }

        /// The inverse: linear light in [0, 1] to the encoded value.
        pub fn $encode(l: $t) -> $t {
            if l <= 0.0031308 {
                12.92 * l
            } else {
                1.055 * l.powf(1.0 / 2.4) - 0.055
            }
        }
    };
}

srgb_curve!(f64, srgb_decode, srgb_encode);
srgb_curve!(f32, srgb_decode_f32, srgb_encode_f32);

/// The display exposure rule (the shared data's): the value at this
/// quantile of the lit (positive) values maps to [`EXPOSURE_WHITE`].
pub const EXPOSURE_QUANTILE: f64 = 0.995;
/// Where the [`EXPOSURE_QUANTILE`] of the lit values lands after exposure.
pub const EXPOSURE_WHITE: f64 = 0.92;

/// The exposure of the display rule: `0.92 / q`, with `q` the 99.5th
/// percentile of the positive values. Zeros (unlit pixels, the black
/// around a rendered sphere) do not count, so a mostly dark image is not
/// over-exposed. 1 when no value is positive.
pub fn display_exposure(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.into_iter().filter(|&x| x > 0.0).collect();
    if v.is_empty() {
        return 1.0;
    }
    let k = ((v.len() as f64 * EXPOSURE_QUANTILE) as usize).min(v.len() - 1);
    EXPOSURE_WHITE / *v.select_nth_unstable_by(k, f64::total_cmp).1
}

/// [`display_exposure`] of `f32` values that `pass` enumerates twice,
/// adding every value (positive or not) to the histogram it is given and
/// returning it ([`crate::quantile::select`]): the same exposure without
/// holding the values, for BTFs larger than memory.
pub fn display_exposure_in_passes<E>(
    pass: impl FnMut(crate::quantile::KeyHistogram) -> Result<crate::quantile::KeyHistogram, E>,
) -> Result<f64, E> {
    let q = crate::quantile::select(true, |n| ((n as f64 * EXPOSURE_QUANTILE) as u64).min(n - 1), pass)?;
    Ok(q.map_or(1.0, |q| EXPOSURE_WHITE / q as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streamed exposure is the in-memory one, value for value.
    #[test]
    fn exposure_in_passes_equals_in_memory() {
        let values: Vec<f32> = (0..5000).map(|i| ((i * 7919) % 1013) as f32 * 0.01 - 2.0).collect();
        let direct = display_exposure(values.iter().map(|&v| v as f64));
        let streamed = display_exposure_in_passes::<()>(|mut h| {
            for chunk in values.chunks(333) {
                h.add(chunk.iter().copied());
            }
            Ok(h)
        })
        .unwrap();
        assert_eq!(direct, streamed);
        assert_eq!(display_exposure_in_passes::<()>(Ok).unwrap(), 1.0);
    }

    /// Fixed values of IEC 61966-2-1, not a round trip: a changed exponent
    /// or breakpoint fails here.
    #[test]
    fn srgb_matches_the_standard() {
        assert!((srgb_decode(0.5) - 0.214_041).abs() < 1e-6);
        assert!((srgb_decode(0.04045) - 0.003_130_8).abs() < 1e-7);
        assert!((srgb_decode(1.0) - 1.0).abs() < 1e-12);
        assert!((srgb_encode(0.18) - 0.461_356).abs() < 1e-5);
        assert!((srgb_encode(0.003_130_8) - 0.040_45).abs() < 1e-6);
        assert!((srgb_decode_f32(0.5) - 0.214_041).abs() < 1e-6);
        assert!((srgb_encode_f32(0.18) - 0.461_356).abs() < 1e-5);
        for i in 0..=255 {
            let c = i as f64 / 255.0;
            assert!((srgb_encode(srgb_decode(c)) - c).abs() < 1e-9);
            assert!((srgb_decode_f32(c as f32) as f64 - srgb_decode(c)).abs() < 1e-6);
        }
    }

    #[test]
    fn exposure_ignores_unlit_values() {
        let lit: Vec<f64> = (1..=1000).map(|i| i as f64 / 1000.0).collect();
        let e = display_exposure(lit.iter().copied());
        // The 99.5th percentile of 0.001..1 is 0.996.
        assert!((e - 0.92 / 0.996).abs() < 1e-12, "{e}");
        let with_zeros = lit.iter().copied().chain(std::iter::repeat_n(0.0, 5000));
        assert_eq!(display_exposure(with_zeros), e);
        assert_eq!(display_exposure([0.0, -1.0]), 1.0);
        assert_eq!(display_exposure(std::iter::empty()), 1.0);
    }
}
