//! The reconstruction settings on the wire: the one conversion between
//! [`ReconstructionSettings`] and `proto::pb::ReconstructionSettings`, for
//! the CLI (submit), the coordinator (validation, tile tasks) and the
//! workers. An enum's 0 value is the default; the defaults live in
//! [`ReconstructionSettings::default`] only.

use planner::{GradientEstimator, Interpolation, OutsideHull, ValueClamp};
use proto::pb;

use crate::manifest::{BasisSettings, ReconstructionSettings};
use crate::tile_output::TileCompression;

/// Largest basis rank a submission may ask for.
pub const MAX_BASIS_RANK: u32 = 1024;

/// Settings that do not convert: an unknown enum value (a newer peer) or
/// a basis field where none belongs. The message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("reconstruction settings: {0}")]
pub struct WireError(pub String);

fn interpolation_to_wire(i: Interpolation) -> pb::Interpolation {
    match i {
        Interpolation::Cubic(GradientEstimator::Local) => pb::Interpolation::CubicLocal,
        Interpolation::Cubic(GradientEstimator::Global) => pb::Interpolation::CubicGlobal,
        Interpolation::Linear => pb::Interpolation::Linear,
        Interpolation::Natural => pb::Interpolation::Natural,
        Interpolation::Basis => pb::Interpolation::Basis,
        Interpolation::BasisResidual => pb::Interpolation::BasisResidual,
    }
}

fn interpolation_from_wire(v: i32) -> Result<Interpolation, WireError> {
    Ok(match pb::Interpolation::try_from(v) {
        Ok(pb::Interpolation::Default) => ReconstructionSettings::default().interpolation,
        Ok(pb::Interpolation::CubicLocal) => Interpolation::Cubic(GradientEstimator::Local),
        Ok(pb::Interpolation::CubicGlobal) => Interpolation::Cubic(GradientEstimator::Global),
        Ok(pb::Interpolation::Linear) => Interpolation::Linear,
        Ok(pb::Interpolation::Natural) => Interpolation::Natural,
        Ok(pb::Interpolation::Basis) => Interpolation::Basis,
        Ok(pb::Interpolation::BasisResidual) => Interpolation::BasisResidual,
        Err(_) => return Err(WireError(format!("interpolation {v} is not a known value"))),
    })
}

fn outside_to_wire(o: OutsideHull) -> pb::OutsideHull {
    match o {
        OutsideHull::Error => pb::OutsideHull::Error,
        OutsideHull::Nearest => pb::OutsideHull::Nearest,
    }
}

fn outside_from_wire(v: i32) -> Result<OutsideHull, WireError> {
    Ok(match pb::OutsideHull::try_from(v) {
        Ok(pb::OutsideHull::Default) => ReconstructionSettings::default().outside_hull,
        Ok(pb::OutsideHull::Error) => OutsideHull::Error,
        Ok(pb::OutsideHull::Nearest) => OutsideHull::Nearest,
        Err(_) => return Err(WireError(format!("outside_hull {v} is not a known value"))),
    })
}

fn clamp_to_wire(c: ValueClamp) -> pb::ValueClamp {
    match c {
        ValueClamp::Local => pb::ValueClamp::Local,
        ValueClamp::SampleRange => pb::ValueClamp::SampleRange,
        ValueClamp::None => pb::ValueClamp::None,
        ValueClamp::NonNegative => pb::ValueClamp::NonNegative,
    }
}

fn clamp_from_wire(v: i32) -> Result<ValueClamp, WireError> {
    Ok(match pb::ValueClamp::try_from(v) {
        Ok(pb::ValueClamp::Default) => ReconstructionSettings::default().clamp,
        Ok(pb::ValueClamp::Local) => ValueClamp::Local,
        Ok(pb::ValueClamp::SampleRange) => ValueClamp::SampleRange,
        Ok(pb::ValueClamp::None) => ValueClamp::None,
        Ok(pb::ValueClamp::NonNegative) => ValueClamp::NonNegative,
        Err(_) => return Err(WireError(format!("clamp {v} is not a known value"))),
    })
}

fn compression_to_wire(c: TileCompression) -> pb::TileCompression {
    match c {
        TileCompression::Rle => pb::TileCompression::Rle,
        TileCompression::Zip => pb::TileCompression::Zip,
        TileCompression::None => pb::TileCompression::None,
    }
}

fn compression_from_wire(v: i32) -> Result<TileCompression, WireError> {
    Ok(match pb::TileCompression::try_from(v) {
        Ok(pb::TileCompression::Default) => ReconstructionSettings::default().tile_compression,
        Ok(pb::TileCompression::Rle) => TileCompression::Rle,
        Ok(pb::TileCompression::Zip) => TileCompression::Zip,
        Ok(pb::TileCompression::None) => TileCompression::None,
        Err(_) => return Err(WireError(format!("tile_compression {v} is not a known value"))),
    })
}

/// The message for typed settings (every choice explicit, never the
/// default value 0).
pub fn to_wire(s: &ReconstructionSettings) -> pb::ReconstructionSettings {
    let b = s.basis.as_ref();
    pb::ReconstructionSettings {
        interpolation: interpolation_to_wire(s.interpolation) as i32,
        outside_hull: outside_to_wire(s.outside_hull) as i32,
        clamp: clamp_to_wire(s.clamp) as i32,
        tile_compression: compression_to_wire(s.tile_compression) as i32,
        basis: b.map_or_else(String::new, |b| b.source.clone()),
        basis_rank: b.and_then(|b| b.rank).unwrap_or(0) as u32,
        basis_ridge: b.and_then(|b| b.ridge).unwrap_or(0.0),
        basis_key: b.map_or_else(String::new, |b| b.key.clone()),
        basis_blake3: b.map_or_else(String::new, |b| b.blake3.clone()),
    }
}

/// Typed settings from a message (None: every default). A basis
/// reconstruction gets its [`BasisSettings`] (source "" = the built-in
/// basis; rank/ridge 0 = chosen at ingest); a basis named for an
/// interpolation that uses none is refused.
pub fn from_wire(m: Option<&pb::ReconstructionSettings>) -> Result<ReconstructionSettings, WireError> {
    let d = pb::ReconstructionSettings::default();
    let m = m.unwrap_or(&d);
    let interpolation = interpolation_from_wire(m.interpolation)?;
    let basis = if interpolation.needs_basis() {
        if m.basis_rank > MAX_BASIS_RANK {
            return Err(WireError(format!("basis_rank {} over {MAX_BASIS_RANK}", m.basis_rank)));
        }
        if !m.basis_ridge.is_finite() || m.basis_ridge < 0.0 || m.basis_ridge > 1e6 {
            return Err(WireError(format!(
                "basis_ridge {} is not a ridge weight",
                m.basis_ridge
            )));
        }
        Some(BasisSettings {
            source: if m.basis.is_empty() {
                btfio::basis::BUILTIN.into()
            } else {
                m.basis.clone()
            },
            rank: (m.basis_rank > 0).then_some(m.basis_rank as usize),
            ridge: (m.basis_ridge > 0.0).then_some(m.basis_ridge),
            key: m.basis_key.clone(),
            blake3: m.basis_blake3.clone(),
        })
    } else {
        if !m.basis.is_empty() || !m.basis_key.is_empty() {
            return Err(WireError(format!(
                "a basis ({:?}) is given but interpolation {interpolation} does not use one",
                if m.basis.is_empty() { &m.basis_key } else { &m.basis }
            )));
        }
        None
    };
    Ok(ReconstructionSettings {
        interpolation,
        outside_hull: outside_from_wire(m.outside_hull)?,
        clamp: clamp_from_wire(m.clamp)?,
        tile_compression: compression_from_wire(m.tile_compression)?,
        basis,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_choice_round_trips_and_zero_is_the_default() {
        assert_eq!(from_wire(None).unwrap(), ReconstructionSettings::default());
        for interpolation in [
            Interpolation::CUBIC,
            Interpolation::Cubic(GradientEstimator::Global),
            Interpolation::Linear,
            Interpolation::Natural,
            Interpolation::Basis,
            Interpolation::BasisResidual,
        ] {
            for clamp in [
                ValueClamp::Local,
                ValueClamp::SampleRange,
                ValueClamp::None,
                ValueClamp::NonNegative,
            ] {
                for outside_hull in [OutsideHull::Error, OutsideHull::Nearest] {
                    for tile_compression in [TileCompression::Rle, TileCompression::Zip, TileCompression::None] {
                        let s = ReconstructionSettings {
                            interpolation,
                            outside_hull,
                            clamp,
                            tile_compression,
                            basis: interpolation.needs_basis().then(|| BasisSettings {
                                source: "builtin".into(),
                                rank: Some(32),
                                ridge: Some(1e-3),
                                key: "runs/j/basis.btfbasis".into(),
                                blake3: "ab".repeat(32),
                            }),
                        };
                        assert_eq!(from_wire(Some(&to_wire(&s))).unwrap(), s);
                    }
                }
            }
        }
    }

    #[test]
    fn unknown_values_and_stray_bases_are_refused() {
        let m = pb::ReconstructionSettings {
            interpolation: 99,
            ..Default::default()
        };
        assert!(from_wire(Some(&m))
            .unwrap_err()
            .to_string()
            .contains("interpolation 99"));
        let m = pb::ReconstructionSettings {
            interpolation: pb::Interpolation::Linear as i32,
            basis: "b.btfbasis".into(),
            ..Default::default()
        };
        assert!(from_wire(Some(&m))
            .unwrap_err()
            .to_string()
            .contains("does not use one"));
        let m = pb::ReconstructionSettings {
            interpolation: pb::Interpolation::Basis as i32,
            basis_rank: 5000,
            ..Default::default()
        };
        assert!(from_wire(Some(&m)).unwrap_err().to_string().contains("basis_rank"));
    }
}
