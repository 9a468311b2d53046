//! The key layout of a job below its output URL:
//!
//! ```text
//! manifest.json              the job manifest (JobManifest)
//! plan.json                  the sampling plan the job reconstructs with
//! input/r{row}_c{col}.tile   a tile's measured samples (tile_input)
//! tiles/r{row}_c{col}.a{n}.exr  a tile's reconstruction by attempt n (tile_output);
//!                            the manifest names the committed attempt
//! done/r{row}_c{col}.json    commit marker: written when a tile is accepted
//! ```

use crate::error::{Result, StoreError};

pub const MANIFEST: &str = "manifest.json";
pub const PLAN: &str = "plan.json";

pub fn tile_input(row: usize, col: usize) -> String {
    format!("input/r{row}_c{col}.tile")
}

/// A tile's output key in a fresh manifest, before an attempt is committed.
pub fn tile_output(row: usize, col: usize) -> String {
    format!("tiles/r{row}_c{col}.exr")
}

/// The output key of one attempt at a tile: each attempt writes its own
/// object, so a late writer from an expired lease cannot replace the
/// object an accepted attempt committed.
pub fn tile_output_attempt(row: usize, col: usize, attempt: u32) -> String {
    format!("tiles/r{row}_c{col}.a{attempt}.exr")
}

/// Whether `key` is an attempt output of tile (row, col).
pub fn is_tile_output(key: &str, row: usize, col: usize) -> bool {
    key.strip_prefix(&format!("tiles/r{row}_c{col}.a"))
        .and_then(|rest| rest.strip_suffix(".exr"))
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

pub fn tile_done(row: usize, col: usize) -> String {
    format!("done/r{row}_c{col}.json")
}

pub const DONE_PREFIX: &str = "done";

/// Checks a relative key from the wire or a manifest: printable ASCII
/// path segments of `[A-Za-z0-9._-]`, no empty, `.` or `..` segment, no
/// leading slash — nothing can point outside the job's prefix.
pub fn validate(key: &str) -> Result<()> {
    let bad = |message: &str| {
        Err(StoreError::Key {
            key: key.chars().take(200).collect(),
            message: message.into(),
        })
    };
    if key.is_empty() || key.len() > 512 {
        return bad("empty or longer than 512 bytes");
    }
    for seg in key.split('/') {
        if seg.is_empty() || seg == "." || seg == ".." {
            return bad("empty, '.' or '..' path segment");
        }
        if !seg.bytes().all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b)) {
            return bad("characters other than A-Z a-z 0-9 . _ - /");
        }
    }
    Ok(())
}

/// Job ids: `[A-Za-z0-9_-]`, 1–64 characters (they become key segments).
pub fn validate_job_id(id: &str) -> Result<()> {
    if id.is_empty() || id.len() > 64 || !id.bytes().all(|b| b.is_ascii_alphanumeric() || b"_-".contains(&b)) {
        return Err(StoreError::Key {
            key: id.chars().take(80).collect(),
            message: "a job id is 1–64 characters of A-Z a-z 0-9 _ -".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traversal_and_odd_keys_are_refused() {
        for bad in [
            "",
            "/abs",
            "a/../b",
            "..",
            "a//b",
            "a/./b",
            "a\\b",
            "tiles/r0 c0.exr",
            "ä",
        ] {
            assert!(validate(bad).is_err(), "{bad:?} accepted");
        }
        for good in [MANIFEST, PLAN, &tile_input(3, 4), &tile_output(0, 12), &tile_done(1, 1)] {
            validate(good).unwrap();
        }
        assert!(is_tile_output(&tile_output_attempt(2, 3, 4), 2, 3));
        assert!(!is_tile_output(&tile_output_attempt(2, 3, 4), 2, 33));
        assert!(!is_tile_output("tiles/r2_c3.a.exr", 2, 3));
        assert!(validate_job_id("job-1_a").is_ok());
        assert!(validate_job_id("../x").is_err());
        assert!(validate_job_id(&"a".repeat(65)).is_err());
    }
}
