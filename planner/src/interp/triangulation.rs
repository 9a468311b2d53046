//! Delaunay triangulation of sample positions (spade), flattened into plain
//! index arrays that the interpolation schemes share.
//!
//! spade uses exact geometric predicates, so the triangulation is
//! deterministic for a given input order. Co-circular points (frequent on
//! the integer HU grid) have several valid Delaunay triangulations; spade
//! picks one by insertion order, which may differ from scipy/Qhull
//! (SPEC §7): compare value for value only on points in general position.

use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, Point2, PositionInTriangulation, Triangulation};

use crate::PlanError;

/// Where a query position lies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Location {
    /// Exactly on sample `i`.
    Vertex(usize),
    /// Inside (or on an edge of) triangle `t`, with barycentric coordinates
    /// relative to the triangle's vertices in order.
    Triangle(usize, [f64; 3]),
    /// Outside the convex hull of the samples.
    Outside,
}

/// The Delaunay triangulation of a set of sample positions, as index arrays.
pub struct SampleTriangulation {
    /// The sample positions, in input order (vertex i is sample i).
    pub points: Vec<[f64; 2]>,
    /// Counter-clockwise vertex triples.
    pub triangles: Vec<[usize; 3]>,
    /// `neighbors[t][k]`: the triangle across the edge opposite vertex k.
    pub neighbors: Vec<[Option<usize>; 3]>,
    /// Sorted Delaunay-edge neighbours of each vertex.
    pub vertex_neighbors: Vec<Vec<usize>>,
    spade: DelaunayTriangulation<Point2<f64>>,
    face_to_triangle: Vec<Option<usize>>,
}

impl SampleTriangulation {
    /// Triangulates the sample positions. Errors (naming the samples) on
    /// fewer than three samples, non-finite or duplicate positions, and
    /// collinear sets that span no triangle.
    pub fn new(points: &[[f64; 2]]) -> Result<Self, PlanError> {
        if points.len() < 3 {
            return Err(PlanError::Interpolation(format!(
                "{} sample(s) cannot be triangulated: at least 3 non-collinear samples are needed",
                points.len()
            )));
        }
        for (i, p) in points.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(PlanError::Interpolation(format!(
                    "sample {i} has a non-finite position {p:?}"
                )));
            }
        }
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by(|&a, &b| points[a].partial_cmp(&points[b]).expect("finite"));
        for w in order.windows(2) {
            if points[w[0]] == points[w[1]] {
                return Err(PlanError::Interpolation(format!(
                    "samples {} and {} share the position {:?} (duplicate sample)",
                    w[0].min(w[1]),
                    w[0].max(w[1]),
                    points[w[0]]
                )));
            }
        }
        let spade_points = points.iter().map(|p| Point2::new(p[0], p[1])).collect();
        let tri = DelaunayTriangulation::<Point2<f64>>::bulk_load_stable(spade_points)
            .map_err(|e| PlanError::Interpolation(format!("triangulation failed: {e:?}")))?;
        if tri.num_inner_faces() == 0 {
            return Err(PlanError::Interpolation(format!(
                "the {} samples are collinear: they span no triangle, so nothing can be interpolated",
                points.len()
            )));
        }
        debug_assert_eq!(tri.num_vertices(), points.len());

        let mut face_to_triangle = vec![None; tri.num_all_faces()];
        let mut triangles = Vec::with_capacity(tri.num_inner_faces());
        for (t, face) in tri.inner_faces().enumerate() {
            face_to_triangle[face.fix().index()] = Some(t);
            triangles.push(face.vertices().map(|v| v.fix().index()));
        }
        let mut neighbors = Vec::with_capacity(triangles.len());
        for face in tri.inner_faces() {
            let verts = face.vertices().map(|v| v.fix().index());
            let mut nb = [None; 3];
            for edge in face.adjacent_edges() {
                let [a, b] = edge.vertices().map(|v| v.fix().index());
                let k = (0..3)
                    .find(|&k| verts[k] != a && verts[k] != b)
                    .expect("edge of the face");
                nb[k] = edge
                    .rev()
                    .face()
                    .as_inner()
                    .and_then(|f| face_to_triangle[f.fix().index()]);
            }
            neighbors.push(nb);
        }
        let vertex_neighbors = (0..points.len())
            .map(|i| {
                let v = tri.vertex(FixedVertexHandle::from_index(i));
                let mut n: Vec<usize> = v.out_edges().map(|e| e.to().fix().index()).collect();
                n.sort_unstable();
                n
            })
            .collect();
        Ok(Self {
            points: points.to_vec(),
            triangles,
            neighbors,
            vertex_neighbors,
            spade: tri,
            face_to_triangle,
        })
    }

    /// Number of samples (vertices).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Locates a query position.
    pub fn locate(&self, q: [f64; 2]) -> Location {
        let pos = Point2::new(q[0], q[1]);
        match self.spade.locate(pos) {
            PositionInTriangulation::OnVertex(v) => Location::Vertex(v.index()),
            PositionInTriangulation::OnFace(f) => {
                let t = self.face_to_triangle[f.index()].expect("inner face");
                Location::Triangle(t, self.barycentric(t, q))
            }
            PositionInTriangulation::OnEdge(e) => {
                let edge = self.spade.directed_edge(e);
                let face = edge.face().as_inner().or_else(|| edge.rev().face().as_inner());
                match face.and_then(|f| self.face_to_triangle[f.fix().index()]) {
                    Some(t) => Location::Triangle(t, self.barycentric(t, q)),
                    None => Location::Outside,
                }
            }
            PositionInTriangulation::OutsideOfConvexHull(_) | PositionInTriangulation::NoTriangulation => {
                Location::Outside
            }
        }
    }

    /// Barycentric coordinates of `q` in triangle `t`.
    pub fn barycentric(&self, t: usize, q: [f64; 2]) -> [f64; 3] {
        let [a, b, c] = self.triangles[t].map(|i| self.points[i]);
        let det = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
        let l0 = ((b[1] - c[1]) * (q[0] - c[0]) + (c[0] - b[0]) * (q[1] - c[1])) / det;
        let l1 = ((c[1] - a[1]) * (q[0] - c[0]) + (a[0] - c[0]) * (q[1] - c[1])) / det;
        [l0, l1, 1.0 - l0 - l1]
    }

    /// Sibson natural-neighbour weights of `q` (empty outside the hull).
    pub fn natural_neighbor_weights(&self, q: [f64; 2]) -> Vec<(usize, f64)> {
        let mut out = Vec::new();
        self.spade
            .natural_neighbor()
            .get_weights(Point2::new(q[0], q[1]), &mut out);
        out.into_iter().map(|(v, w)| (v.index(), w)).collect()
    }

    /// The sample nearest to `q`.
    pub fn nearest_sample(&self, q: [f64; 2]) -> usize {
        self.spade
            .nearest_neighbor(Point2::new(q[0], q[1]))
            .map(|v| v.fix().index())
            .expect("a triangulation with samples has a nearest one")
    }

    /// Centroid of triangle `t`.
    pub fn centroid(&self, t: usize) -> [f64; 2] {
        let [a, b, c] = self.triangles[t].map(|i| self.points[i]);
        [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_square_triangulates_into_two_triangles() {
        let t = SampleTriangulation::new(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]).unwrap();
        assert_eq!(t.triangles.len(), 2);
        assert_eq!(
            t.neighbors.iter().flatten().flatten().count(),
            2,
            "one shared edge, seen from both sides"
        );
        assert_eq!(t.vertex_neighbors.iter().map(Vec::len).sum::<usize>(), 10, "5 edges");
        assert_eq!(t.locate([0.0, 1.0]), Location::Vertex(3));
        assert_eq!(t.locate([2.0, 1.0]), Location::Outside);
        match t.locate([0.25, 0.5]) {
            Location::Triangle(tri, b) => {
                let p = t.triangles[tri].map(|i| t.points[i]);
                let x: f64 = (0..3).map(|k| b[k] * p[k][0]).sum();
                let y: f64 = (0..3).map(|k| b[k] * p[k][1]).sum();
                assert!((x - 0.25).abs() < 1e-12 && (y - 0.5).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn degenerate_sample_sets_are_clear_errors() {
        let e = SampleTriangulation::new(&[[0.0, 0.0], [1.0, 0.0]])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("at least 3"), "{e}");
        let e = SampleTriangulation::new(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("collinear"), "{e}");
        let e = SampleTriangulation::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("samples 1 and 3"), "{e}");
        let e = SampleTriangulation::new(&[[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("sample 1"), "{e}");
    }
}
