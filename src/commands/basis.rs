//! `btf basis learn | builtin | info`.

use std::time::Instant;

use anyhow::{ensure, Context, Result};
use btfio::BtfArchive;
use planner::basis::{learn, Basis, LearnConfig};
use planner::Layout;

use crate::cli::{BasisBuiltinArgs, BasisCommand, BasisInfoArgs, BasisLearnArgs};
use btfio::FullBtf;

pub fn run(cmd: BasisCommand) -> Result<()> {
    match cmd {
        BasisCommand::Learn(a) => run_learn(a),
        BasisCommand::Builtin(a) => run_builtin(a),
        BasisCommand::Info(a) => run_info(a),
    }
}

fn run_learn(args: BasisLearnArgs) -> Result<()> {
    ensure!(args.k >= 1, "--k must be at least 1");
    ensure!(args.max_pixels >= 1, "--max-pixels must be at least 1");
    let t = Instant::now();
    let mut rows = Vec::new();
    let mut layout: Option<Layout> = None;
    let mut sources = Vec::new();
    for path in &args.input {
        let archive = BtfArchive::open(path, None)?;
        if let Some(l) = &layout {
            ensure!(
                l.directions == archive.layout().directions,
                "{} has layout {:?} ({} directions), unlike the first archive's {:?} ({} directions)",
                path.display(),
                archive.layout().name,
                archive.layout().len(),
                l.name,
                l.len()
            );
        } else {
            layout = Some(archive.layout().clone());
        }
        let full = FullBtf::load(&archive, btfio::DEFAULT_MEMORY_LIMIT).with_context(|| {
            format!(
                "reading every pair of {} (a basis is learned from full archives)",
                path.display()
            )
        })?;
        let stride = full.pixels().div_ceil(args.max_pixels).max(1);
        rows.extend(btfeval::basis::rows_of(&full, stride));
        sources.push(path.display().to_string());
        eprintln!("read {} ({} px, every {stride}th used)", path.display(), full.pixels());
    }
    let layout = layout.expect("at least one input");
    let (mut basis, stats) = learn(
        &layout,
        &rows,
        LearnConfig {
            k: args.k,
            seed: args.seed,
            ..LearnConfig::default()
        },
    )?;
    if let Some(p) = basis.provenance.as_object_mut() {
        p.insert(
            "name".into(),
            args.output
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("basis")
                .into(),
        );
        p.insert("sources".into(), serde_json::json!(sources));
        p.insert("captured_energy".into(), stats.captured_energy.into());
    }
    btfeval::basis::write_atomically(&args.output, &basis.to_bytes())
        .with_context(|| format!("writing {}", args.output.display()))?;
    println!(
        "learned {} basis vectors over {} pairs from {} rows ({} skipped) of {} archive(s): {:.4} of the energy; \
         wrote {} in {:.1} s",
        basis.k,
        basis.n_pairs,
        stats.rows,
        stats.skipped,
        args.input.len(),
        stats.captured_energy,
        args.output.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

fn run_builtin(args: BasisBuiltinArgs) -> Result<()> {
    let layout = if args.layout == "ubo2003" {
        Layout::ubo2003()
    } else {
        Layout::from_ring_spec("rings", &btfeval::material::parse_rings(&args.layout)?)?
    };
    let basis = btfeval::basis::builtin(&layout)?;
    btfeval::basis::write_atomically(&args.output, &basis.to_bytes())
        .with_context(|| format!("writing {}", args.output.display()))?;
    println!(
        "wrote the built-in basis ({} vectors over {} pairs) to {}",
        basis.k,
        basis.n_pairs,
        args.output.display()
    );
    Ok(())
}

fn run_info(args: BasisInfoArgs) -> Result<()> {
    let bytes = std::fs::read(&args.basis).with_context(|| format!("reading {}", args.basis.display()))?;
    let basis = Basis::from_bytes(&bytes).with_context(|| format!("basis {}", args.basis.display()))?;
    let layout = basis.validate()?;
    let total: f64 = basis.singular_values.iter().map(|s| s * s).sum();
    let share = |k: usize| basis.singular_values.iter().take(k).map(|s| s * s).sum::<f64>() / total.max(1e-300);
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "layout": layout.name,
                "directions": layout.len(),
                "pairs": basis.n_pairs,
                "k": basis.k,
                "singular_values": basis.singular_values,
                "provenance": basis.provenance,
            })
        );
        return Ok(());
    }
    println!(
        "{}: {} vectors over {} pairs (layout {:?}, {} directions); of the k vectors' energy the first 8 / 32 / 64 hold {:.3} / {:.3} / {:.3}",
        args.basis.display(),
        basis.k,
        basis.n_pairs,
        layout.name,
        layout.len(),
        share(8),
        share(32),
        share(64)
    );
    println!("provenance: {}", basis.provenance);
    Ok(())
}
