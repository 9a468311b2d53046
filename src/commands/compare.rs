//! `btf compare`: metrics of two 8-bit images.

use anyhow::Result;

use crate::cli::CompareArgs;
use btfeval::metrics::{compare_images, Rgb8Image};

pub fn run(args: CompareArgs) -> Result<()> {
    let (a, b) = (Rgb8Image::read_png(&args.a)?, Rgb8Image::read_png(&args.b)?);
    let m = compare_images(&a, &b)?;
    if args.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        println!("MSE      {:.4}", m.mse);
        match m.psnr {
            Some(p) => println!("PSNR     {p:.3} dB"),
            None => println!("PSNR     ∞ (identical images)"),
        }
        println!("ΔE76     {:.4}", m.delta_e76);
        println!("ΔE2000   {:.4}", m.delta_e2000);
        println!("SSIM     {:.5}", m.ssim);
    }
    Ok(())
}
