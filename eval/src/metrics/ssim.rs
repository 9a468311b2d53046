//! SSIM (Wang, Bovik, Sheikh, Simoncelli 2004) with an 11 × 11 Gaussian
//! window (σ = 1.5, truncated at 3.5 σ), K1 = 0.01, K2 = 0.03, L = 255,
//! population (not sample) covariances, borders reflected for filtering
//! and the 5-pixel margin left out of the mean — the settings of
//! scikit-image's `structural_similarity(gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False, data_range=255)`. Colour: computed on each
//! sRGB channel separately and averaged (scikit-image with `channel_axis`).

const SIGMA: f64 = 1.5;
const RADIUS: usize = 5; // int(3.5 σ + 0.5)

fn kernel() -> Vec<f64> {
    let w: Vec<f64> = (0..=2 * RADIUS)
        .map(|i| {
            let x = i as f64 - RADIUS as f64;
            (-x * x / (2.0 * SIGMA * SIGMA)).exp()
        })
        .collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|v| v / s).collect()
}

/// scipy.ndimage 'reflect' indexing: (d c b a | a b c d | d c b a).
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let period = 2 * n;
    let mut j = i.rem_euclid(period);
    if j >= n {
        j = period - 1 - j;
    }
    j as usize
}

fn gaussian_filter(img: &[f64], w: usize, h: usize) -> Vec<f64> {
    let k = kernel();
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = (0..k.len())
                .map(|i| k[i] * img[y * w + reflect(x as isize + i as isize - RADIUS as isize, w)])
                .sum();
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (0..k.len())
                .map(|i| k[i] * tmp[reflect(y as isize + i as isize - RADIUS as isize, h) * w + x])
                .sum();
        }
    }
    out
}

/// SSIM of two single-channel images (values on a 0–255 scale).
pub fn ssim_channel(a: &[f64], b: &[f64], w: usize, h: usize) -> f64 {
    let (c1, c2) = ((0.01f64 * 255.0).powi(2), (0.03f64 * 255.0).powi(2));
    let prod = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).collect::<Vec<f64>>();
    let ux = gaussian_filter(a, w, h);
    let uy = gaussian_filter(b, w, h);
    let uxx = gaussian_filter(&prod(a, a), w, h);
    let uyy = gaussian_filter(&prod(b, b), w, h);
    let uxy = gaussian_filter(&prod(a, b), w, h);
    let mut sum = 0.0;
    let mut count = 0usize;
    for y in RADIUS..h.saturating_sub(RADIUS) {
        for x in RADIUS..w.saturating_sub(RADIUS) {
            let i = y * w + x;
            let (vx, vy, vxy) = (uxx[i] - ux[i] * ux[i], uyy[i] - uy[i] * uy[i], uxy[i] - ux[i] * uy[i]);
            let s = ((2.0 * ux[i] * uy[i] + c1) * (2.0 * vxy + c2))
                / ((ux[i] * ux[i] + uy[i] * uy[i] + c1) * (vx + vy + c2));
            sum += s;
            count += 1;
        }
    }
    if count == 0 {
        f64::NAN
    } else {
        sum / count as f64
    }
}
