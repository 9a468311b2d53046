//! The basis file format (`.btfbasis`), version 1, little-endian:
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `BTFBASIS` |
//! | 4 | format version (u32, 1) |
//! | 4 | header length H (u32, at most 16 MiB) |
//! | H | UTF-8 JSON header: `{"layout": <plan layout>, "pairs": n², "k": K, "singular_values": [K numbers], "provenance": {...}}` |
//! | 4·n²·K | the basis vectors as f32, pair-major (`pair · K + vector`) |
//!
//! Nothing follows the values. Every size is checked against the file's
//! length before anything is allocated.

use serde::{Deserialize, Serialize};

use super::Basis;
use crate::plan::LayoutSpec;
use crate::PlanError;

/// The magic bytes that open a `.btfbasis` file.
pub const BASIS_MAGIC: &[u8; 8] = b"BTFBASIS";
/// The `.btfbasis` format version this crate reads and writes.
pub const BASIS_FORMAT_VERSION: u32 = 1;
const MAX_HEADER: usize = 16 << 20;

#[derive(Serialize, Deserialize)]
struct Header {
    layout: LayoutSpec,
    pairs: usize,
    k: usize,
    singular_values: Vec<f64>,
    #[serde(default)]
    provenance: serde_json::Value,
}

impl Basis {
    /// The basis as a `.btfbasis` file (format in this module's doc).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&Header {
            layout: self.layout.clone(),
            pairs: self.n_pairs,
            k: self.k,
            singular_values: self.singular_values.clone(),
            provenance: self.provenance.clone(),
        })
        .expect("a basis header always serialises");
        let mut out = Vec::with_capacity(16 + header.len() + self.vectors.len() * 4);
        out.extend_from_slice(BASIS_MAGIC);
        out.extend_from_slice(&BASIS_FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&header);
        for v in &self.vectors {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Parses and validates a `.btfbasis` file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Basis, PlanError> {
        let bad = |m: String| PlanError::InvalidArgument(format!("not a valid basis file: {m}"));
        if bytes.len() < 16 || &bytes[..8] != BASIS_MAGIC {
            return Err(bad("it does not start with BTFBASIS".into()));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if version != BASIS_FORMAT_VERSION {
            return Err(bad(format!(
                "format version {version}; this build reads version {BASIS_FORMAT_VERSION}"
            )));
        }
        let h = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes")) as usize;
        if h > MAX_HEADER || 16 + h > bytes.len() {
            return Err(bad(format!("header of {h} bytes in a file of {} bytes", bytes.len())));
        }
        let header: Header =
            serde_json::from_slice(&bytes[16..16 + h]).map_err(|e| bad(format!("header JSON: {e}")))?;
        let body = &bytes[16 + h..];
        let expected = header.pairs.checked_mul(header.k).and_then(|v| v.checked_mul(4));
        if expected != Some(body.len()) {
            return Err(bad(format!(
                "{} value bytes after the header, expected {} pairs × k = {} × 4",
                body.len(),
                header.pairs,
                header.k
            )));
        }
        let vectors = body
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        let basis = Basis {
            layout: header.layout,
            n_pairs: header.pairs,
            k: header.k,
            vectors,
            singular_values: header.singular_values,
            provenance: header.provenance,
        };
        basis.validate()?;
        Ok(basis)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Layout;

    fn tiny() -> Basis {
        let layout = Layout::from_ring_spec("rings", &[(0.0, 1), (45.0, 4)]).unwrap();
        let n = layout.len();
        Basis {
            layout: LayoutSpec::of(&layout),
            n_pairs: n * n,
            k: 2,
            vectors: (0..n * n * 2).map(|i| i as f32 * 0.5).collect(),
            singular_values: vec![2.0, 1.0],
            provenance: serde_json::json!({"test": true}),
        }
    }

    #[test]
    fn a_basis_round_trips_and_damage_is_named() {
        let b = tiny();
        let bytes = b.to_bytes();
        assert_eq!(Basis::from_bytes(&bytes).unwrap(), b);
        let e = Basis::from_bytes(&bytes[..bytes.len() - 4]).unwrap_err().to_string();
        assert!(e.contains("value bytes"), "{e}");
        let e = Basis::from_bytes(b"BTFBASIX\x01\0\0\0\0\0\0\0")
            .unwrap_err()
            .to_string();
        assert!(e.contains("BTFBASIS"), "{e}");
        let mut v = bytes.clone();
        v[8] = 9;
        assert!(Basis::from_bytes(&v).unwrap_err().to_string().contains("version 9"));
        let mut v = bytes.clone();
        v[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(Basis::from_bytes(&v).unwrap_err().to_string().contains("header of"));
        let mut nan = b.clone();
        nan.vectors[3] = f32::NAN;
        let e = Basis::from_bytes(&nan.to_bytes()).unwrap_err().to_string();
        assert!(e.contains("pair 1, vector 1"), "{e}");
    }
}
