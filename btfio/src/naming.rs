//! UBO2003 image names: `tv{θv:03}_pv{φv:03}/tl{θi:03} pl{φi:03} tv{θv:03} pv{φv:03}.ext`
//! (whole degrees; SPEC §2, ../shared/data/README.md).

use planner::{Direction, Layout};

/// The angles a file name states, in whole degrees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairName {
    /// Light polar angle θi (`tl`).
    pub theta_light: u32,
    /// Light azimuth φi (`pl`).
    pub phi_light: u32,
    /// View polar angle θv (`tv`).
    pub theta_view: u32,
    /// View azimuth φv (`pv`).
    pub phi_view: u32,
}

/// Parses the file-name part (any folder prefix is ignored, the folder is
/// informational) of an image entry; `Err` says what is wrong.
pub fn parse_pair_name(entry: &str) -> Result<PairName, String> {
    let file = entry.rsplit(['/', '\\']).next().unwrap_or(entry);
    let stem = file.rsplit_once('.').map(|(s, _)| s).ok_or("no file extension")?;
    let parts: Vec<&str> = stem.split(' ').collect();
    if parts.len() != 4 {
        return Err(format!(
            "expected 4 space-separated fields 'tlTTT plPPP tvTTT pvPPP', found {}",
            parts.len()
        ));
    }
    let mut vals = [0u32; 4];
    for (k, (part, prefix)) in parts.iter().zip(["tl", "pl", "tv", "pv"]).enumerate() {
        let digits = part
            .strip_prefix(prefix)
            .ok_or_else(|| format!("field {} is {part:?}, expected it to start with {prefix:?}", k + 1))?;
        if digits.is_empty() || digits.len() > 3 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!("field {part:?} needs 1-3 digits after {prefix:?}"));
        }
        vals[k] = digits.parse().map_err(|e| format!("field {part:?}: {e}"))?;
    }
    Ok(PairName {
        theta_light: vals[0],
        phi_light: vals[1],
        theta_view: vals[2],
        phi_view: vals[3],
    })
}

/// Whole-degree angles of a direction as written in names.
fn rounded(d: &Direction) -> (u32, u32) {
    let t = d.theta_deg.round() as u32;
    let p = (d.phi_deg.rem_euclid(360.0).round() as u32) % 360;
    (t, p)
}

/// The archive entry name of pair (light, view) in `layout`.
pub fn pair_entry_name(layout: &Layout, light: usize, view: usize, ext: &str) -> String {
    let (tl, pl) = rounded(&layout.directions[light]);
    let (tv, pv) = rounded(&layout.directions[view]);
    format!("tv{tv:03}_pv{pv:03}/tl{tl:03} pl{pl:03} tv{tv:03} pv{pv:03}.{ext}")
}

/// Errors when two directions of a layout get the same whole-degree name
/// (the archive could not tell them apart).
pub fn check_unique_names(layout: &Layout) -> Result<(), String> {
    let mut seen = std::collections::HashMap::new();
    for (i, d) in layout.directions.iter().enumerate() {
        let mut key = rounded(d);
        if key.0 == 0 {
            key.1 = 0; // azimuth is meaningless at the pole
        }
        if let Some(j) = seen.insert(key, i) {
            return Err(format!(
                "layout {:?}: directions {j} and {i} both round to θ={}°, φ={}° in file names",
                layout.name, key.0, key.1
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        let l = Layout::ubo2003();
        let name = pair_entry_name(&l, 38, 80, "jpg");
        assert_eq!(name, "tv075_pv345/tl060 pl018 tv075 pv345.jpg");
        let p = parse_pair_name(&name).unwrap();
        assert_eq!(
            (p.theta_light, p.phi_light, p.theta_view, p.phi_view),
            (60, 18, 75, 345)
        );
    }

    #[test]
    fn names_must_tell_directions_apart() {
        use planner::Direction;
        assert!(check_unique_names(&Layout::ubo2003()).is_ok());
        let close =
            Layout::from_directions("close", vec![Direction::new(30.0, 10.0), Direction::new(30.0, 10.3)]).unwrap();
        let e = check_unique_names(&close).unwrap_err();
        assert!(e.contains("directions 0 and 1"), "{e}");
        // φ = −30° is written as 330°, not 0°.
        let neg = Layout::from_directions(
            "neg",
            vec![Direction {
                theta_deg: 30.0,
                phi_deg: -30.0,
            }],
        )
        .unwrap();
        assert!(pair_entry_name(&neg, 0, 0, "exr").ends_with("pv330.exr"));
    }

    #[test]
    fn bad_names_say_why() {
        assert!(parse_pair_name("tl060 pl018 tv075.jpg")
            .unwrap_err()
            .contains("4 space-separated"));
        assert!(parse_pair_name("tl060 px018 tv075 pv345.jpg")
            .unwrap_err()
            .contains("\"pl\""));
        assert!(parse_pair_name("tl060 pl01a tv075 pv345.jpg")
            .unwrap_err()
            .contains("digits"));
        assert!(parse_pair_name("noext").is_err());
    }
}
