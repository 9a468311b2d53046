//! UBO2014 `.btf` (DFMF) files: the shared test file's probe values, lazy
//! tiles, the file's layout through reconstruct, both signatures, colour
//! model 11 against its forward transform, and hostile headers.

mod common;

use std::path::Path;
use std::process::Command;

use btfio::{BtfArchive, Rect};

fn btf_file() -> std::path::PathBuf {
    common::shared_file("weave-gold-16.K16.btf")
}

#[test]
fn every_probe_value_matches_to_1e5_relative() {
    let a = BtfArchive::open(btf_file(), None).unwrap();
    assert_eq!(a.layout().name, "ubo2003");
    assert_eq!(a.image_size(), (16, 16));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(common::shared_file("weave-gold-16.K16.json")).unwrap()).unwrap();
    let probes = json["probes"]["values"].as_array().unwrap();
    assert!(probes.len() >= 5);
    for p in probes {
        let g = |k: &str| p[k].as_u64().unwrap() as usize;
        let (view, light, x, y) = (g("view"), g("light"), g("x"), g("y"));
        let img = a.read_image(light, view).unwrap();
        for c in 0..3 {
            let want = p["decoded_rgb"][c].as_f64().unwrap();
            let got = img.data[(y * 16 + x) * 3 + c] as f64;
            let rel = (got - want).abs() / want.abs().max(1e-6);
            assert!(rel <= 1e-5, "probe {p}: channel {c} {got} vs {want} ({rel:e})");
        }
    }
}

#[test]
fn tiles_decode_only_their_pixels_and_agree_with_images() {
    let a = BtfArchive::open(btf_file(), None).unwrap();
    let rect = Rect {
        x: 3,
        y: 5,
        width: 7,
        height: 4,
    };
    let pairs = [(0, 0), (40, 12), (80, 80)];
    let tile = a.read_tile(&pairs, rect).unwrap();
    for (s, &(l, v)) in pairs.iter().enumerate() {
        assert_eq!(tile.sample_crop(s), rect.crop(&a.read_image(l, v).unwrap()));
    }
}

#[test]
fn reconstruct_and_info_take_a_ubo2014_file() {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.json");
    let bin = env!("CARGO_BIN_EXE_btf");
    let run = |args: &[&str]| {
        let out = Command::new(bin).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let file = btf_file();
    let f = file.to_str().unwrap();
    let info: serde_json::Value = serde_json::from_str(&run(&["info", f, "--json"])).unwrap();
    assert_eq!(info["format"], "ubo2014");
    assert!(info["container"].as_str().unwrap().contains("K = [16, 16, 16]"));
    run(&[
        "plan",
        "--layout",
        "ubo2003",
        "--strategy",
        "uniform",
        "--target-samples",
        "900",
        "-o",
        plan.to_str().unwrap(),
    ]);
    let out = dir.path().join("out");
    let text = run(&[
        "reconstruct",
        "-i",
        f,
        "-p",
        plan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--tile",
        "8",
    ]);
    assert!(text.contains("reconstructed 6561 pairs"), "{text}");
    // The simulated measurement runs on it too.
    let sim = run(&[
        "simulate",
        "--input",
        f,
        "--strategy",
        "uniform",
        "--samples",
        "900",
        "--render-size",
        "32",
        "--json",
    ]);
    assert!(sim.trim().lines().last().unwrap().contains("\"strategy\""), "{sim}");
}

/// Rewrites the shared file: `edit` gets the bytes and returns the new ones.
fn variant(dir: &Path, name: &str, edit: impl FnOnce(Vec<u8>) -> Vec<u8>) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, edit(std::fs::read(btf_file()).unwrap())).unwrap();
    p
}

const META: usize = 10; // meta block start with the 'R' signature
const META_SIZE: usize = 408;
const VIEWS: usize = META + META_SIZE; // view count
const WIDTH: usize = VIEWS + 4 + 81 * (12 + 8 * 81);
const MODEL: usize = WIDTH + 8 + 4 + 4;
const CHANNEL0: usize = MODEL + 4 + 12 + 36;

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn open_err(p: &Path) -> String {
    BtfArchive::open(p, None)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_else(|| "opened".into())
}

#[test]
fn the_signature_without_rotations_reads_the_same() {
    let dir = tempfile::tempdir().unwrap();
    // Drop the 'R' and the rotation count: the !DFMF08FC form.
    let p = variant(dir.path(), "plain.btf", |mut b| {
        assert_eq!(b[9], b'R');
        b.drain(WIDTH + 8..WIDTH + 12);
        b.remove(9);
        b
    });
    let a = BtfArchive::open(&p, None).unwrap();
    let b = BtfArchive::open(btf_file(), None).unwrap();
    assert!(a.describe().contains("!DFMF08FC ") && b.describe().contains("!DFMF08FCR"));
    assert_eq!(a.read_image(7, 33).unwrap(), b.read_image(7, 33).unwrap());
}

#[test]
fn hostile_headers_are_clear_errors_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    type Edit = Box<dyn FnOnce(Vec<u8>) -> Vec<u8>>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "views",
            Box::new(|mut b| {
                put_u32(&mut b, VIEWS, u32::MAX);
                b
            }),
            "view count",
        ),
        (
            "image",
            Box::new(|mut b| {
                put_u32(&mut b, WIDTH, 1_000_000_000);
                put_u32(&mut b, WIDTH + 4, 1_000_000_000);
                b
            }),
            "image width",
        ),
        (
            "meta",
            Box::new(|mut b| {
                put_u32(&mut b, META, 400);
                b
            }),
            "meta block size",
        ),
        (
            "model",
            Box::new(|mut b| {
                put_u32(&mut b, MODEL, 3);
                b
            }),
            "colour model",
        ),
        (
            "scalar",
            Box::new(|mut b| {
                b[CHANNEL0] = 3;
                b
            }),
            "scalar size",
        ),
        (
            "k",
            Box::new(|mut b| {
                put_u32(&mut b, CHANNEL0 + 1, 1 << 30);
                b
            }),
            "channel R K",
        ),
        (
            "shape",
            Box::new(|mut b| {
                put_u32(&mut b, CHANNEL0 + 5, 256);
                put_u32(&mut b, CHANNEL0 + 9, 6561);
                b
            }),
            "factor shape",
        ),
        (
            "trailing",
            Box::new(|mut b| {
                b.extend_from_slice(b"junk");
                b
            }),
            "4 bytes follow",
        ),
        (
            "nan",
            Box::new(|mut b| {
                // U of channel R, pair (light 2, view 0), component 3: half NaN.
                let at = CHANNEL0 + 13 + 2 * 16 + 2 * (2 * 16 + 3);
                b[at..at + 2].copy_from_slice(&half::f16::NAN.to_le_bytes());
                b
            }),
            "channel R U (light 2, view 0) component 3",
        ),
        (
            "signature",
            Box::new(|mut b| {
                b[1] = b'X';
                b
            }),
            "nor a UBO2014 .btf file",
        ),
    ];
    for (name, edit, want) in cases {
        let p = variant(dir.path(), &format!("{name}.btf"), edit);
        let e = open_err(&p);
        assert!(e.contains(want), "{name}: {e}");
    }
    // Every truncation is an error (never a panic or an allocation of the claim).
    let full = std::fs::read(btf_file()).unwrap();
    for cut in [
        5,
        9,
        12,
        300,
        VIEWS + 2,
        VIEWS + 1000,
        WIDTH + 6,
        CHANNEL0 + 3,
        CHANNEL0 + 100,
        full.len() - 1,
    ] {
        let p = dir.path().join(format!("cut{cut}.btf"));
        std::fs::write(&p, &full[..cut]).unwrap();
        assert!(BtfArchive::open(&p, None).is_err(), "truncated at {cut} opened");
    }
}

/// A minimal DFMF file: `n` directions, `w × h` px, K = 1, f32 factors.
fn tiny_dfmf(path: &Path, model: u32, dirs: &[(f32, f32)], w: u32, h: u32, u: [&[f32]; 3], sxv: [&[f32]; 3]) {
    let mut b = b"!DFMF08FCR".to_vec();
    let mut meta = Vec::new();
    meta.extend_from_slice(&4u32.to_le_bytes()); // version
    meta.extend_from_slice(&[0u8; 240]);
    meta.extend_from_slice(&[0u8; 16]); // ppmm, rgb scale
    meta.extend_from_slice(&0u32.to_le_bytes()); // cosine flag
    meta.extend_from_slice(&0u32.to_le_bytes()); // xml length
    meta.extend_from_slice(&3u32.to_le_bytes());
    for c in ["R", "G", "B"] {
        meta.extend_from_slice(&1u32.to_le_bytes());
        meta.extend_from_slice(c.as_bytes());
    }
    b.extend_from_slice(&(meta.len() as u32 + 4).to_le_bytes());
    b.extend_from_slice(&meta);
    b.extend_from_slice(&(dirs.len() as u32).to_le_bytes());
    for &(t, p) in dirs {
        b.extend_from_slice(&t.to_le_bytes());
        b.extend_from_slice(&p.to_le_bytes());
        b.extend_from_slice(&(dirs.len() as u32).to_le_bytes());
        for &(t, p) in dirs {
            b.extend_from_slice(&t.to_le_bytes());
            b.extend_from_slice(&p.to_le_bytes());
        }
    }
    for v in [w, h, 0, 1, model] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&[0u8; 48]);
    for c in 0..3 {
        b.push(4);
        for v in [1, (dirs.len() * dirs.len()) as u32, w * h] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&1f32.to_le_bytes()); // S
        for v in u[c].iter().chain(sxv[c]) {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn log_yuv_decodes_by_the_exact_inverse_of_its_forward_transform() {
    // Forward (btflib undecorrelate.m, model 11, read backwards): YUV = M⁻¹ rgb,
    // c0 = ln(Y + ε), c1 = U / (Y + ε), c2 = V / (Y + ε). With K = 1 and U = 1
    // the file stores c itself; decoding must give rgb back.
    let m = [[1.0, 0.0, 1.13983], [1.0, -0.39465, -0.5806], [1.0, 2.03211, 0.0f64]];
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let inv = |r: usize, c: usize| {
        let (r1, r2) = ((c + 1) % 3, (c + 2) % 3);
        let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
        (m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]) / det
    };
    let pixels = [
        [0.2, 0.5, 0.1],
        [3.0, 2.5, 4.0],
        [0.001, 0.002, 0.0005],
        [0.0, 0.0, 0.0],
    ];
    let mut c = [Vec::new(), Vec::new(), Vec::new()];
    for rgb in pixels {
        let yuv: Vec<f64> = (0..3).map(|r| (0..3).map(|k| inv(r, k) * rgb[k]).sum()).collect();
        let e = yuv[0] + 1e-5;
        c[0].push(e.ln() as f32);
        c[1].push((yuv[1] / e) as f32);
        c[2].push((yuv[2] / e) as f32);
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("yuv.btf");
    // One direction (the normal): a 1 × 1 HU image; 2 × 2 px.
    tiny_dfmf(
        &p,
        11,
        &[(0.0, 0.0)],
        2,
        2,
        [&[1.0], &[1.0], &[1.0]],
        [&c[0], &c[1], &c[2]],
    );
    let a = BtfArchive::open(&p, None).unwrap();
    assert_eq!(a.layout().len(), 1);
    assert!(a.layout().name.starts_with("ubo2014:"));
    let img = a.read_image(0, 0).unwrap();
    for (i, rgb) in pixels.iter().enumerate() {
        for (k, want) in rgb.iter().enumerate() {
            let got = img.data[i * 3 + k] as f64;
            assert!(
                (got - want).abs() <= 1e-5 * want.abs().max(1.0),
                "pixel {i} channel {k}: {got} vs {want}"
            );
        }
    }
    // RGB model: plain U · SxV.
    let q = dir.path().join("rgb.btf");
    tiny_dfmf(
        &q,
        0,
        &[(0.0, 0.0)],
        2,
        1,
        [&[2.0], &[1.0], &[0.5]],
        [&[1.0, 3.0], &[1.0, 3.0], &[1.0, 3.0]],
    );
    let img = BtfArchive::open(&q, None).unwrap().read_image(0, 0).unwrap();
    assert_eq!(img.data, vec![2.0, 1.0, 0.5, 6.0, 3.0, 1.5]);
}
