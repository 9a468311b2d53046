//! Direction layouts: the list of (θ, φ) directions a BTF is measured in.
//!
//! A layout is data, never a hard-coded 81: UBO2003 is built in, any other
//! layout comes from a list of directions. The same layout is used for
//! light and view (SPEC §2); HU indices are positions in this list.

use serde::{Deserialize, Serialize};

use crate::PlanError;

/// One direction on the hemisphere, in degrees.
///
/// θ is the elevation from the surface normal (0 = normal), φ the azimuth
/// from image right (+X) towards image up (+Y), in [0, 360).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Direction {
    /// Elevation from the surface normal (0 = normal), degrees.
    pub theta_deg: f64,
    /// Azimuth from image right (+X) towards image up (+Y), degrees.
    pub phi_deg: f64,
}

impl Direction {
    /// A direction from (θ, φ) in degrees; φ is wrapped into [0, 360).
    pub fn new(theta_deg: f64, phi_deg: f64) -> Self {
        Self {
            theta_deg,
            phi_deg: phi_deg.rem_euclid(360.0),
        }
    }

    /// Unit vector (x, y, z) with z along the surface normal.
    pub fn unit_vector(&self) -> [f64; 3] {
        let (t, p) = (self.theta_deg.to_radians(), self.phi_deg.to_radians());
        [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
    }
}

/// A ring of directions sharing one elevation, as a range of layout indices
/// with azimuths ascending.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ring {
    /// Elevation shared by the ring's directions, degrees.
    pub theta_deg: f64,
    /// First layout index of the ring.
    pub start: usize,
    /// Number of directions in the ring.
    pub len: usize,
}

impl Ring {
    /// The layout indices of the ring.
    pub fn indices(&self) -> std::ops::Range<usize> {
        self.start..self.start + self.len
    }
}

/// An ordered list of directions, optionally organised into elevation rings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// Layout name (e.g. `ubo2003`).
    pub name: String,
    /// The directions in layout order; HU indices are positions in this list.
    pub directions: Vec<Direction>,
    /// Elevation rings in index order, if the directions are grouped by
    /// elevation with ascending azimuth (needed for HU↔AU and the planner).
    pub rings: Option<Vec<Ring>>,
}

/// Tolerance (degrees) when matching angles, e.g. rounded file-name angles.
pub const ANGLE_TOLERANCE_DEG: f64 = 0.51;

impl Layout {
    /// The Bonn UBO2003 layout: rings θ = 0, 15, 30, 45, 60, 75° with
    /// 1, 6, 12, 18, 20, 24 azimuths evenly spaced from φ = 0, spiralling
    /// from the pole down (SPEC §2).
    pub fn ubo2003() -> Self {
        Self::from_ring_spec(
            "ubo2003",
            &[(0.0, 1), (15.0, 6), (30.0, 12), (45.0, 18), (60.0, 20), (75.0, 24)],
        )
        .expect("the built-in UBO2003 ring spec is valid")
    }

    /// A layout of elevation rings, each `(θ, n)` holding `n` azimuths
    /// evenly spaced from φ = 0, in the given order.
    pub fn from_ring_spec(name: &str, rings: &[(f64, usize)]) -> Result<Self, PlanError> {
        let mut dirs = Vec::new();
        for &(theta, n) in rings {
            if n == 0 {
                return Err(PlanError::InvalidLayout(format!("ring θ={theta}° has no directions")));
            }
            for k in 0..n {
                dirs.push(Direction::new(theta, 360.0 * k as f64 / n as f64));
            }
        }
        Self::from_directions(name, dirs)
    }

    /// A layout from any list of directions. Rings are detected when the
    /// directions come grouped by elevation with ascending azimuth.
    pub fn from_directions(name: &str, directions: Vec<Direction>) -> Result<Self, PlanError> {
        if directions.is_empty() {
            return Err(PlanError::InvalidLayout("a layout needs at least one direction".into()));
        }
        for (i, d) in directions.iter().enumerate() {
            if !d.theta_deg.is_finite() || !d.phi_deg.is_finite() || !(0.0..=90.0).contains(&d.theta_deg) {
                return Err(PlanError::InvalidLayout(format!(
                    "direction {i} has θ={}°, φ={}°: θ must be finite and in [0, 90]",
                    d.theta_deg, d.phi_deg
                )));
            }
        }
        for i in 0..directions.len() {
            for j in 0..i {
                if angular_distance_deg(&directions[i], &directions[j]) < 1e-6 {
                    return Err(PlanError::InvalidLayout(format!(
                        "directions {j} and {i} are the same (θ={}°, φ={}°)",
                        directions[i].theta_deg, directions[i].phi_deg
                    )));
                }
            }
        }
        let rings = detect_rings(&directions);
        Ok(Self {
            name: name.to_string(),
            directions,
            rings,
        })
    }

    /// A layout by name; only built-in names are known here (files carry
    /// their own direction lists).
    pub fn by_name(name: &str) -> Result<Self, PlanError> {
        match name.to_ascii_lowercase().as_str() {
            "ubo2003" => Ok(Self::ubo2003()),
            other => Err(PlanError::InvalidLayout(format!(
                "unknown layout name {other:?} (built in: ubo2003)"
            ))),
        }
    }

    /// Number of directions.
    pub fn len(&self) -> usize {
        self.directions.len()
    }

    /// Whether the layout has no directions.
    pub fn is_empty(&self) -> bool {
        self.directions.is_empty()
    }

    /// Index of the direction matching (θ, φ) within [`ANGLE_TOLERANCE_DEG`]
    /// in each angle (φ compared modulo 360°, ignored at the pole).
    pub fn find(&self, theta_deg: f64, phi_deg: f64) -> Option<usize> {
        self.directions.iter().position(|d| {
            (d.theta_deg - theta_deg).abs() <= ANGLE_TOLERANCE_DEG
                && (d.theta_deg.abs() < 1e-9 || azimuth_difference_deg(d.phi_deg, phi_deg) <= ANGLE_TOLERANCE_DEG)
        })
    }
}

/// |a − b| on the circle, in [0, 180].
pub fn azimuth_difference_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// Great-circle angle between two directions, in degrees.
pub fn angular_distance_deg(a: &Direction, b: &Direction) -> f64 {
    let (u, v) = (a.unit_vector(), b.unit_vector());
    let dot = crate::vec3::dot(u, v).clamp(-1.0, 1.0);
    dot.acos().to_degrees()
}

fn detect_rings(dirs: &[Direction]) -> Option<Vec<Ring>> {
    let mut rings: Vec<Ring> = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        match rings.last_mut() {
            Some(r) if (r.theta_deg - d.theta_deg).abs() < 1e-9 => {
                let prev = dirs[i - 1].phi_deg;
                if d.phi_deg <= prev {
                    return None; // azimuths must ascend inside a ring
                }
                r.len += 1;
            }
            _ => {
                if rings.iter().any(|r| (r.theta_deg - d.theta_deg).abs() < 1e-9) {
                    return None; // an elevation appears in two separate groups
                }
                rings.push(Ring {
                    theta_deg: d.theta_deg,
                    start: i,
                    len: 1,
                });
            }
        }
    }
    Some(rings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ubo2003_has_81_directions_in_spiral_order() {
        let l = Layout::ubo2003();
        assert_eq!(l.len(), 81);
        let rings = l.rings.as_ref().unwrap();
        assert_eq!(
            rings.iter().map(|r| r.len).collect::<Vec<_>>(),
            vec![1, 6, 12, 18, 20, 24]
        );
        assert_eq!(l.directions[0], Direction::new(0.0, 0.0));
        assert_eq!(l.directions[1], Direction::new(15.0, 0.0));
        assert_eq!(l.directions[2], Direction::new(15.0, 60.0));
        assert_eq!(l.directions[7], Direction::new(30.0, 0.0));
        assert_eq!(l.directions[80], Direction::new(75.0, 345.0));
        assert_eq!(rings[4].start, 1 + 6 + 12 + 18);
    }

    #[test]
    fn find_matches_rounded_angles() {
        let l = Layout::ubo2003();
        assert_eq!(l.find(60.0, 18.0), Some(38));
        assert_eq!(l.find(0.0, 123.0), Some(0), "azimuth is meaningless at the pole");
        assert_eq!(l.find(60.0, 17.0), None);
        assert_eq!(l.find(75.0, 360.0), Some(57), "φ = 360 is φ = 0");
    }

    #[test]
    fn unordered_directions_have_no_rings() {
        let l = Layout::from_directions(
            "x",
            vec![
                Direction::new(30.0, 90.0),
                Direction::new(30.0, 0.0),
                Direction::new(0.0, 0.0),
            ],
        )
        .unwrap();
        assert!(l.rings.is_none());
    }

    #[test]
    fn bad_layouts_are_errors() {
        assert!(Layout::from_directions("x", vec![]).is_err());
        assert!(Layout::from_directions("x", vec![Direction::new(95.0, 0.0)]).is_err());
        assert!(Layout::from_directions("x", vec![Direction::new(f64::NAN, 0.0)]).is_err());
        let dup = vec![Direction::new(30.0, 0.0), Direction::new(30.0, 360.0)];
        assert!(Layout::from_directions("x", dup).is_err());
        assert!(Layout::by_name("nope").is_err());
    }
}
