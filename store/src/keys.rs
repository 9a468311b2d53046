//! The key layout of a job below its output URL. Everything a job writes
//! lives in its own run folder, so a job never overwrites, and never
//! deletes, what another job at the same output owns:
//!
//! ```text
//! manifest.json                           the manifest of the job that owns the output
//! runs/{job}/plan.json                    the sampling plan the job reconstructs with
//! runs/{job}/input/r{row}_c{col}.tile     a tile's measured samples (tile_input)
//! runs/{job}/tiles/r{row}_c{col}.{lease}.exr  a tile's reconstruction by one lease (tile_output);
//!                                         the manifest names the committed one
//! runs/{job}/done/r{row}_c{col}.json      commit marker: written when a tile is accepted
//! ```
//!
//! Lease ids are unique across coordinator restarts, so a stale worker
//! (a revoked or expired lease, or one from before a restart) writes an
//! object that is never the committed one.

use crate::error::{Result, StoreError};

/// The manifest's key, at the top of the output (outside the run folders).
pub const MANIFEST: &str = "manifest.json";
/// The folder holding every job's run folder.
pub const RUNS_PREFIX: &str = "runs";

/// The folder of a coordinator's state store (`--state`, its own
/// location, not a job's output) that holds one record per job.
pub const JOB_RECORDS: &str = "jobs";

/// A job's record in the state store: its spec as submitted, from which a
/// restarted coordinator resumes it.
pub fn job_record(job: &str) -> String {
    format!("{JOB_RECORDS}/{job}.json")
}

/// The record that a job has ended (its phase and message): such a job is
/// listed after a restart, not resumed.
pub fn job_ended(job: &str) -> String {
    format!("{JOB_RECORDS}/{job}.ended")
}

/// The folder of one job's objects.
pub fn run_prefix(job: &str) -> String {
    format!("{RUNS_PREFIX}/{job}")
}

/// The sampling plan the job reconstructs with.
pub fn plan(job: &str) -> String {
    format!("{RUNS_PREFIX}/{job}/plan.json")
}

/// The basis of a basis reconstruction (truncated to the fit's rank).
pub fn basis(job: &str) -> String {
    format!("{RUNS_PREFIX}/{job}/basis.btfbasis")
}

/// A tile's measured samples ([`crate::tile_input`]).
pub fn tile_input(job: &str, row: usize, col: usize) -> String {
    format!("{RUNS_PREFIX}/{job}/input/r{row}_c{col}.tile")
}

/// A tile's output key in a fresh manifest, before an attempt is committed.
pub fn tile_output(job: &str, row: usize, col: usize) -> String {
    format!("{RUNS_PREFIX}/{job}/tiles/r{row}_c{col}.exr")
}

/// The folder of a job's tile outputs.
pub fn tiles_prefix(job: &str) -> String {
    format!("{RUNS_PREFIX}/{job}/tiles")
}

/// The output key of one lease on a tile: each lease writes its own object,
/// so a late writer (an expired or revoked lease, a worker from before a
/// restart) cannot replace the object an accepted lease committed.
pub fn tile_output_attempt(job: &str, row: usize, col: usize, lease: &str) -> String {
    format!("{RUNS_PREFIX}/{job}/tiles/r{row}_c{col}.{lease}.exr")
}

/// Whether `key` is a lease output of tile (row, col) of `job`.
pub fn is_tile_output(job: &str, key: &str, row: usize, col: usize) -> bool {
    key.strip_prefix(&format!("{RUNS_PREFIX}/{job}/tiles/r{row}_c{col}."))
        .and_then(|rest| rest.strip_suffix(".exr"))
        .is_some_and(|n| !n.is_empty() && !n.contains('/') && !n.contains('.'))
}

/// The commit marker of a tile, written when the tile is accepted.
pub fn tile_done(job: &str, row: usize, col: usize) -> String {
    format!("{RUNS_PREFIX}/{job}/done/r{row}_c{col}.json")
}

/// The folder of a job's commit markers.
pub fn done_prefix(job: &str) -> String {
    format!("{RUNS_PREFIX}/{job}/done")
}

/// Whether `key` (relative to an output) is something this tool writes:
/// the manifest, a run folder, or the layout of versions before run
/// folders (`plan.json`, `input/`, `tiles/`, `done/`). Anything else is the
/// user's, and an output holding it is refused unless overwriting is asked
/// for (and even then it is left alone).
pub fn is_tool_key(key: &str) -> bool {
    let legacy = |prefix: &str, suffix: &str| {
        key.strip_prefix(prefix)
            .is_some_and(|rest| rest.ends_with(suffix) && !rest.contains('/'))
    };
    key == MANIFEST
        || key == "plan.json"
        || key.starts_with(&format!("{RUNS_PREFIX}/"))
        || legacy("input/", ".tile")
        || legacy("tiles/", ".exr")
        || legacy("done/", ".json")
}

/// The job that owns a key of a run folder (`runs/{job}/…`).
pub fn run_of(key: &str) -> Option<&str> {
    key.strip_prefix(&format!("{RUNS_PREFIX}/"))?.split('/').next()
}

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
        for good in [
            MANIFEST,
            &plan("j"),
            &tile_input("j", 3, 4),
            &tile_output("j", 0, 12),
            &tile_done("j", 1, 1),
        ] {
            validate(good).unwrap();
            assert!(is_tool_key(good), "{good}");
        }
        let lease = "lease-19a-3f2c-7";
        assert!(is_tile_output("j", &tile_output_attempt("j", 2, 3, lease), 2, 3));
        assert!(!is_tile_output("j", &tile_output_attempt("j", 2, 3, lease), 2, 33));
        assert!(!is_tile_output("k", &tile_output_attempt("j", 2, 3, lease), 2, 3));
        assert!(!is_tile_output("j", "runs/j/tiles/r2_c3..exr", 2, 3));
        assert_eq!(run_of(&tile_done("job-7", 0, 0)), Some("job-7"));
        for user in ["notes.txt", "tiles/sub/x.exr", "photos/a.jpg", "input/a.png"] {
            assert!(!is_tool_key(user), "{user}");
        }
        assert!(is_tool_key("tiles/r0_c0.a1.exr") && is_tool_key("done/r0_c0.json"));
        assert!(validate_job_id("job-1_a").is_ok());
        assert!(validate_job_id("../x").is_err());
        assert!(validate_job_id(&"a".repeat(65)).is_err());
    }
}
