//! Archive readers and writers: the shared data, round trips, tiles, and
//! every malformed-input error (each names the entry or pair).

mod common;

use std::io::Write;
use std::path::Path;

use btfio::codec::{encode_exr_half, RgbImage};
use btfio::synth::{SynthParams, SyntheticBtf};
use btfio::{write_btf, ArchiveForm, BtfArchive, Rect};
use common::shared_file;
use planner::Layout;

fn image(w: usize, h: usize, f: impl Fn(usize) -> f32) -> RgbImage {
    RgbImage {
        width: w,
        height: h,
        data: (0..w * h * 3).map(f).collect(),
    }
}

fn exr(img: &RgbImage) -> Vec<u8> {
    encode_exr_half(img).unwrap().0
}

/// A float32 EXR holding exactly the given values (NaN and Inf included,
/// which the half-float writer would clamp).
fn raw_exr_f32(img: &RgbImage) -> Vec<u8> {
    use exr::prelude::*;
    let w = img.width;
    let data = img.data.clone();
    let channels = SpecificChannels::rgb(move |pos: Vec2<usize>| {
        let i = (pos.y() * w + pos.x()) * 3;
        (data[i], data[i + 1], data[i + 2])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    Image::from_layer(Layer::new(
        (img.width, img.height),
        LayerAttributes::default(),
        Encoding::UNCOMPRESSED,
        channels,
    ))
    .write()
    .to_buffered(&mut out)
    .unwrap();
    out.into_inner()
}

/// Writes a zip with the given (name, bytes) entries.
fn write_zip(path: &Path, entries: &[(&str, Vec<u8>)]) {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let opts = zip::write::SimpleFileOptions::default();
    for (name, bytes) in entries {
        z.start_file(*name, opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
}

fn open_err(path: &Path) -> String {
    BtfArchive::open(path, None).unwrap_err().to_string()
}

#[test]
fn shared_jpeg_archive_opens_and_decodes_srgb_to_linear() {
    let a = BtfArchive::open(shared_file("weave-gold-32.ubo2003.zip"), None).unwrap();
    assert_eq!(a.image_count(), 6561);
    assert_eq!(a.image_size(), (32, 32));
    assert_eq!(a.layout().len(), 81);
    let img = a.read_image(40, 70).unwrap();
    assert!(img.data.iter().all(|v| (0.0..=1.0).contains(v)));
    // 8-bit sRGB decodes to the 256 linear levels only.
    let levels: Vec<f32> = (0..=255)
        .map(|i| btfio::codec::srgb_to_linear(i as f32 / 255.0))
        .collect();
    assert!(img.data.iter().all(|v| levels.iter().any(|l| (l - v).abs() < 1e-6)));
}

#[test]
fn shared_exr_archive_is_hdr() {
    let a = BtfArchive::open(shared_file("weave-gold-16.exr.zip"), None).unwrap();
    assert_eq!(a.image_size(), (16, 16));
    let max = (0..81)
        .map(|l| a.read_image(l, 81 - 1 - l.min(80)).unwrap())
        .flat_map(|i| i.data)
        .fold(0.0f32, f32::max);
    assert!(max > 0.0);
    // The specular configuration light (45°, 0°), view (45°, 180°) exceeds 1 (HDR).
    let l = a.layout().find(45.0, 0.0).unwrap();
    let v = a.layout().find(45.0, 180.0).unwrap();
    let peak = a.read_image(l, v).unwrap().data.into_iter().fold(0.0f32, f32::max);
    assert!(peak > 1.0, "peak {peak}");
}

#[test]
fn tiles_equal_crops_of_whole_images() {
    let a = BtfArchive::open(shared_file("leather-dark-32.ubo2003.zip"), None).unwrap();
    let pairs = [(0, 0), (10, 50), (80, 80)];
    let rect = Rect {
        x: 5,
        y: 20,
        width: 9,
        height: 7,
    };
    let t = a.read_tile(&pairs, rect).unwrap();
    for (s, &(l, v)) in pairs.iter().enumerate() {
        assert_eq!(t.sample_crop(s), rect.crop(&a.read_image(l, v).unwrap()));
    }
    let e = a
        .read_tile(
            &pairs,
            Rect {
                x: 30,
                y: 0,
                width: 9,
                height: 7,
            },
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("(x 30, y 0, 9×7 px) does not fit the 32×32"), "{e}");
}

#[test]
fn exr_folder_and_zip_round_trip_through_writer_and_reader() {
    let dir = tempfile::tempdir().unwrap();
    let s = SyntheticBtf::new(
        SynthParams {
            size: 6,
            ..Default::default()
        },
        Layout::ubo2003(),
    );
    for (form, name) in [(ArchiveForm::ExrFolder, "folder"), (ArchiveForm::ExrZip, "a.zip")] {
        let path = dir.path().join(name);
        let stats = write_btf(&path, &s.layout, form, |l, v| Ok(s.image(l, v))).unwrap();
        assert_eq!(stats.images, 6561);
        let a = BtfArchive::open(&path, None).unwrap();
        assert_eq!(a.image_count(), 6561);
        for (l, v) in [(0, 0), (33, 12), (80, 79)] {
            let want = s.image(l, v);
            let got = a.read_image(l, v).unwrap();
            for (x, y) in want.data.iter().zip(&got.data) {
                assert!((x - y).abs() <= x.abs() * 1e-3 + 1e-7, "{name} ({l},{v}): {x} vs {y}");
            }
        }
    }
}

#[test]
fn jpeg_zip_written_by_synth_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let s = SyntheticBtf::new(
        SynthParams {
            size: 8,
            ..Default::default()
        },
        Layout::ubo2003(),
    );
    let path = dir.path().join("j.zip");
    write_btf(
        &path,
        &s.layout,
        ArchiveForm::JpegZip {
            exposure: 0.5,
            quality: 95,
        },
        |l, v| Ok(s.image(l, v)),
    )
    .unwrap();
    let a = BtfArchive::open(&path, None).unwrap();
    assert_eq!(a.format(), btfio::ImageFormat::Jpeg);
    assert_eq!(a.image_size(), (8, 8));
    a.read_image(5, 5).unwrap();
}

#[test]
fn a_layout_other_than_ubo2003_round_trips_via_layout_json() {
    let dir = tempfile::tempdir().unwrap();
    let layout = Layout::from_ring_spec("small", &[(0.0, 1), (40.0, 4), (70.0, 8)]).unwrap();
    let path = dir.path().join("small");
    write_btf(&path, &layout, ArchiveForm::ExrFolder, |l, v| {
        Ok(image(2, 2, |i| (l * 13 + v + i) as f32))
    })
    .unwrap();
    let a = BtfArchive::open(&path, None).unwrap();
    assert_eq!(a.layout(), &layout);
    assert_eq!(a.image_count(), 13 * 13);
    assert_eq!(a.read_image(12, 3).unwrap().data[0], (12 * 13 + 3) as f32);
}

#[test]
fn malformed_archives_name_the_entry() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = exr(&image(4, 4, |i| i as f32 * 0.01));
    let name0 = "tv000_pv000/tl000 pl000 tv000 pv000.exr";

    // A name that does not parse.
    let p = d.join("badname.zip");
    write_zip(
        &p,
        &[
            (name0, good.clone()),
            ("tv000_pv000/tl000 pl000 tv000.exr", good.clone()),
        ],
    );
    let e = open_err(&p);
    assert!(
        e.contains("\"tv000_pv000/tl000 pl000 tv000.exr\"") && e.contains("does not parse"),
        "{e}"
    );

    // A direction that is not in the layout.
    let p = d.join("layout.zip");
    write_zip(
        &p,
        &[(name0, good.clone()), ("x/tl010 pl000 tv000 pv000.exr", good.clone())],
    );
    let e = open_err(&p);
    assert!(
        e.contains("θ=10°, φ=0°") && e.contains("not in layout \"ubo2003\""),
        "{e}"
    );

    // Two images of one pair.
    let p = d.join("dup.zip");
    write_zip(
        &p,
        &[
            (name0, good.clone()),
            ("other/tl000 pl000 tv000 pv000.exr", good.clone()),
        ],
    );
    let e = open_err(&p);
    assert!(e.contains("both the image of pair (light 0, view 0)"), "{e}");

    // No images at all; not a zip.
    let p = d.join("empty.zip");
    write_zip(&p, &[("readme.txt", b"hello".to_vec())]);
    assert!(open_err(&p).contains("holds no .jpg or .exr image"));
    let p = d.join("garbage.zip");
    std::fs::write(&p, b"definitely not a zip").unwrap();
    assert!(open_err(&p).contains("neither a folder, a readable zip file nor a UBO2014"));
    assert!(open_err(&d.join("absent.zip")).contains("cannot open"));

    // Unreadable, wrong-size and non-finite images fail when read, naming the entry.
    let n1 = "tv000_pv000/tl015 pl000 tv000 pv000.exr";
    let n2 = "tv000_pv000/tl015 pl060 tv000 pv000.exr";
    let n3 = "tv000_pv000/tl015 pl120 tv000 pv000.jpg";
    let mut nan = image(4, 4, |i| i as f32);
    nan.data[5 * 3 + 2] = f32::NAN;
    let p = d.join("bad-images.zip");
    write_zip(
        &p,
        &[
            (name0, good.clone()),
            (n1, exr(&image(5, 4, |_| 0.0))),
            (n2, raw_exr_f32(&nan)),
            (n3, b"\xff\xd8 broken jpeg".to_vec()),
        ],
    );
    let a = BtfArchive::open(&p, None).unwrap();
    a.read_image(0, 0).unwrap();
    let e = a.read_image(1, 0).unwrap_err().to_string();
    assert!(e.contains(n1) && e.contains("5×4 px, expected 4×4"), "{e}");
    let e = a.read_image(2, 0).unwrap_err().to_string();
    assert!(e.contains(n2) && e.contains("pixel (x 1, y 1) channel 2 is NaN"), "{e}");
    let e = a.read_image(3, 0).unwrap_err().to_string();
    assert!(e.contains(n3) && e.contains("cannot read"), "{e}");
    let e = a.read_image(4, 0).unwrap_err().to_string();
    assert!(
        e.contains("missing image for pair (light 4, view 0)") && e.contains("tl015 pl180 tv000 pv000"),
        "{e}"
    );
}

#[test]
fn negative_values_are_kept_and_infinite_ones_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("neg.zip");
    let neg = image(2, 2, |i| -(i as f32));
    let mut inf = image(2, 2, |_| 1.0);
    inf.data[3] = f32::INFINITY; // pixel (x 1, y 0), red
    write_zip(
        &p,
        &[
            ("a/tl000 pl000 tv000 pv000.exr", exr(&neg)),
            ("a/tl015 pl000 tv000 pv000.exr", raw_exr_f32(&inf)),
        ],
    );
    let a = BtfArchive::open(&p, None).unwrap();
    assert_eq!(
        a.read_image(0, 0).unwrap().data,
        neg.data,
        "negative values are data, kept as they are"
    );
    let e = a.read_image(1, 0).unwrap_err().to_string();
    assert!(e.contains("pixel (x 1, y 0) channel 0 is inf"), "{e}");
    // The writer clamps values beyond the half-float range and counts them.
    let mut big = image(2, 2, |_| 1.0);
    big.data[0] = 1e9;
    assert_eq!(encode_exr_half(&big).unwrap().1, 1);
}
