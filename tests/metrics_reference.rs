//! `btf compare` metrics against independent references: the 34 published
//! CIEDE2000 test pairs (Sharma, Wu, Dalal 2005, Table 1) and scikit-image
//! (CIEDE2000, rgb2lab, SSIM), each to ≤ 1e-4.

mod common;

use btfeval::metrics::color::{delta_e2000, delta_e76, srgb8_to_lab};
use btfeval::metrics::{compare_images, Rgb8Image};
use common::{run_python, Rng};

/// Sharma, Wu, Dalal (2005), Table 1: L1 a1 b1 L2 a2 b2 ΔE00.
const SHARMA: [[f64; 7]; 34] = [
    [50.0000, 2.6772, -79.7751, 50.0000, 0.0000, -82.7485, 2.0425],
    [50.0000, 3.1571, -77.2803, 50.0000, 0.0000, -82.7485, 2.8615],
    [50.0000, 2.8361, -74.0200, 50.0000, 0.0000, -82.7485, 3.4412],
    [50.0000, -1.3802, -84.2814, 50.0000, 0.0000, -82.7485, 1.0000],
    [50.0000, -1.1848, -84.8006, 50.0000, 0.0000, -82.7485, 1.0000],
    [50.0000, -0.9009, -85.5211, 50.0000, 0.0000, -82.7485, 1.0000],
    [50.0000, 0.0000, 0.0000, 50.0000, -1.0000, 2.0000, 2.3669],
    [50.0000, -1.0000, 2.0000, 50.0000, 0.0000, 0.0000, 2.3669],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0009, 7.1792],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0010, 7.1792],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0011, 7.2195],
    [50.0000, 2.4900, -0.0010, 50.0000, -2.4900, 0.0012, 7.2195],
    [50.0000, -0.0010, 2.4900, 50.0000, 0.0009, -2.4900, 4.8045],
    [50.0000, -0.0010, 2.4900, 50.0000, 0.0010, -2.4900, 4.8045],
    [50.0000, -0.0010, 2.4900, 50.0000, 0.0011, -2.4900, 4.7461],
    [50.0000, 2.5000, 0.0000, 50.0000, 0.0000, -2.5000, 4.3065],
    [50.0000, 2.5000, 0.0000, 73.0000, 25.0000, -18.0000, 27.1492],
    [50.0000, 2.5000, 0.0000, 61.0000, -5.0000, 29.0000, 22.8977],
    [50.0000, 2.5000, 0.0000, 56.0000, -27.0000, -3.0000, 31.9030],
    [50.0000, 2.5000, 0.0000, 58.0000, 24.0000, 15.0000, 19.4535],
    [50.0000, 2.5000, 0.0000, 50.0000, 3.1736, 0.5854, 1.0000],
    [50.0000, 2.5000, 0.0000, 50.0000, 3.2972, 0.0000, 1.0000],
    [50.0000, 2.5000, 0.0000, 50.0000, 1.8634, 0.5757, 1.0000],
    [50.0000, 2.5000, 0.0000, 50.0000, 3.2592, 0.3350, 1.0000],
    [60.2574, -34.0099, 36.2677, 60.4626, -34.1751, 39.4387, 1.2644],
    [63.0109, -31.0961, -5.8663, 62.8187, -29.7946, -4.0864, 1.2630],
    [61.2901, 3.7196, -5.3901, 61.4292, 2.2480, -4.9620, 1.8731],
    [35.0831, -44.1164, 3.7933, 35.0232, -40.0716, 1.5901, 1.8645],
    [22.7233, 20.0904, -46.6940, 23.0331, 14.9730, -42.5619, 2.0373],
    [36.4612, 47.8580, 18.3852, 36.2715, 50.5065, 21.2231, 1.4146],
    [90.8027, -2.0831, 1.4410, 91.1528, -1.6435, 0.0447, 1.4441],
    [90.9257, -0.5406, -0.9208, 88.6381, -0.8985, -0.7239, 1.5381],
    [6.7747, -0.2908, -2.4247, 5.8714, -0.0985, -2.2286, 0.6377],
    [2.0776, 0.0795, -1.1350, 0.9033, -0.0636, -0.5514, 0.9082],
];

fn lab(p: &[f64]) -> [f64; 3] {
    [p[0], p[1], p[2]]
}

#[test]
fn ciede2000_matches_the_published_sharma_pairs() {
    for (i, p) in SHARMA.iter().enumerate() {
        let d = delta_e2000(lab(&p[..3]), lab(&p[3..6]));
        assert!((d - p[6]).abs() <= 1e-4, "pair {}: {d} vs {}", i + 1, p[6]);
        let sym = delta_e2000(lab(&p[3..6]), lab(&p[..3]));
        assert!((d - sym).abs() < 1e-12, "pair {} is symmetric", i + 1);
    }
    assert_eq!(delta_e76([50.0, 0.0, 0.0], [53.0, 4.0, 0.0]), 5.0);
}

/// A test image: smooth gradients, a sharp edge and deterministic noise.
fn image(w: usize, h: usize, seed: u64, shift: f64) -> Rgb8Image {
    let mut rng = Rng(seed);
    let mut data = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let edge = if (x as f64 + shift) > w as f64 * 0.6 { 60.0 } else { 0.0 };
            for c in 0..3 {
                let base =
                    40.0 + 150.0 * (x as f64 / w as f64) * (1.0 - c as f64 * 0.3) + 50.0 * (y as f64 * 0.2).sin();
                let v = base + edge + 25.0 * (rng.next() - 0.5);
                data.push(v.clamp(0.0, 255.0).round() as u8);
            }
        }
    }
    Rgb8Image {
        width: w,
        height: h,
        data,
    }
}

#[test]
fn metrics_match_scikit_image() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (image(64, 48, 1, 0.0), image(64, 48, 2, 3.0));
    let (pa, pb) = (dir.path().join("a.png"), dir.path().join("b.png"));
    a.write_png(&pa).unwrap();
    b.write_png(&pb).unwrap();
    let mut rng = Rng(5);
    let mut pairs: Vec<Vec<f64>> = SHARMA.iter().map(|p| p[..6].to_vec()).collect();
    for _ in 0..300 {
        pairs.push(vec![
            rng.next() * 100.0,
            (rng.next() - 0.5) * 200.0,
            (rng.next() - 0.5) * 200.0,
            rng.next() * 100.0,
            (rng.next() - 0.5) * 200.0,
            (rng.next() - 0.5) * 200.0,
        ]);
    }
    let colors: Vec<[u8; 3]> = (0..500)
        .map(|i| [(i * 37 % 256) as u8, (i * 101 % 256) as u8, (i * 53 % 256) as u8])
        .chain([[0, 0, 0], [255, 255, 255], [1, 2, 3]])
        .collect();
    let case = serde_json::json!({"lab_pairs": pairs, "colors": colors, "image_a": pa, "image_b": pb});
    let path = dir.path().join("case.json");
    std::fs::write(&path, case.to_string()).unwrap();
    let r: serde_json::Value =
        serde_json::from_str(run_python("check_metrics.py", &[path.to_str().unwrap()]).trim()).unwrap();

    for (i, p) in pairs.iter().enumerate() {
        let want = r["ciede2000"][i].as_f64().unwrap();
        let got = delta_e2000(lab(&p[..3]), lab(&p[3..6]));
        assert!((got - want).abs() <= 1e-4, "pair {i}: {got} vs skimage {want}");
    }
    for (i, c) in colors.iter().enumerate() {
        let got = srgb8_to_lab(*c);
        for k in 0..3 {
            let want = r["lab"][i][k].as_f64().unwrap();
            assert!(
                (got[k] - want).abs() <= 1e-6,
                "colour {c:?}: {got:?} vs {}",
                r["lab"][i]
            );
        }
    }
    let m = compare_images(&a, &b).unwrap();
    let (ssim, mse) = (r["ssim"].as_f64().unwrap(), r["mse"].as_f64().unwrap());
    println!("SSIM ours {} skimage {ssim}; MSE ours {} numpy {mse}", m.ssim, m.mse);
    assert!((m.ssim - ssim).abs() <= 1e-4, "SSIM {} vs skimage {ssim}", m.ssim);
    assert!((m.mse - mse).abs() <= 1e-9 * mse.max(1.0));
    // The command prints the same numbers.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_btf"))
        .args(["compare", pa.to_str().unwrap(), pb.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["ssim"].as_f64().unwrap() - m.ssim).abs() < 1e-12);
    assert!(v["delta_e2000"].as_f64().unwrap() > 0.0);
    // Identical images: zero error, PSNR reported as null.
    let same = compare_images(&a, &a).unwrap();
    assert_eq!((same.mse, same.psnr, same.delta_e2000), (0.0, None, 0.0));
    assert!((same.ssim - 1.0).abs() < 1e-12);
    // Size mismatch is an error.
    assert!(compare_images(&a, &image(32, 48, 1, 0.0)).is_err());
}
