// Times EXR compressions for a cluster tile (16×16 px × 6561 pairs, half RGB).
use exr::prelude::*;
use std::io::Cursor;
use std::time::Instant;
fn main() {
    let path = std::env::args().nth(1).expect("a tile EXR");
    let img = btfio::codec::decode_exr(&std::fs::read(path).unwrap()).unwrap();
    let (w, h) = (img.width, img.height);
    let data: Vec<f16> = img.data.iter().map(|&v| f16::from_f32(v)).collect();
    for (name, comp) in [
        ("zip16", Compression::ZIP16),
        ("zip1", Compression::ZIP1),
        ("rle", Compression::RLE),
        ("piz", Compression::PIZ),
        ("none", Compression::Uncompressed),
    ] {
        for parallel in [false, true] {
            let t = Instant::now();
            let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
                let i = (pos.y() * w + pos.x()) * 3;
                (data[i], data[i + 1], data[i + 2])
            });
            let enc = Encoding {
                compression: comp,
                blocks: Blocks::ScanLines,
                line_order: LineOrder::Increasing,
            };
            let layer = Layer::new((w, h), LayerAttributes::default(), enc, channels);
            let mut out = Cursor::new(Vec::new());
            let img = Image::from_layer(layer);
            if parallel {
                img.write().to_buffered(&mut out).unwrap();
            } else {
                img.write().non_parallel().to_buffered(&mut out).unwrap();
            }
            println!(
                "{name:6} parallel={parallel:5} {:7.1} ms {:6.2} MB",
                t.elapsed().as_secs_f64() * 1e3,
                out.into_inner().len() as f64 / 1e6
            );
        }
    }
}
