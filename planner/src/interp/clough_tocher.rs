//! Clough–Tocher C1 cubic element and the vertex-gradient estimators.
//!
//! The element is the one of scipy's `CloughTocher2DInterpolator`
//! (`scipy/interpolate/_interpnd.pyx`, `_clough_tocher_2d_single`): a cubic
//! Bézier patch on each of the three micro-triangles around the centroid,
//! with the cross-boundary derivative taken along the direction to the
//! neighbour's centroid (affine invariant), and along the centroid
//! direction on hull edges. It is linear in the vertex values and vertex
//! gradients, so [`element_weights`] returns those nine weights.
//!
//! Two gradient estimators, both linear in the sample values:
//! * [`local_gradients`]: a weighted least-squares quadratic fit over each
//!   vertex's Delaunay neighbours (sparse: a gradient depends only on nearby
//!   samples, so the whole interpolation is one sparse matrix);
//! * [`GlobalGradientSystem`]: scipy's global estimator
//!   (`estimate_gradients_2d_global`): the gradients minimising the summed
//!   squared second derivative of the edge cubics, i.e. the fixed point of
//!   scipy's Gauss–Seidel iteration, assembled as the sparse SPD system
//!   `A g = B f` and solved exactly.

use super::triangulation::SampleTriangulation;

/// Per-triangle constants of the element: the three cross-derivative
/// direction parameters `g[k]` (scipy's notation).
pub fn cross_direction_parameters(tri: &SampleTriangulation, t: usize) -> [f64; 3] {
    let mut g = [-0.5; 3];
    for (k, gk) in g.iter_mut().enumerate() {
        let Some(nb) = tri.neighbors[t][k] else {
            continue;
        };
        let c = tri.barycentric(t, tri.centroid(nb));
        *gk = match k {
            0 => (2.0 * c[2] + c[1] - 1.0) / (2.0 - 3.0 * c[2] - 3.0 * c[1]),
            1 => (2.0 * c[0] + c[2] - 1.0) / (2.0 - 3.0 * c[0] - 3.0 * c[2]),
            _ => (2.0 * c[1] + c[0] - 1.0) / (2.0 - 3.0 * c[1] - 3.0 * c[0]),
        };
    }
    g
}

/// Evaluates the element on triangle vertices `p` with values `f` and
/// gradients `df` at barycentric position `b`.
pub fn evaluate(p: [[f64; 2]; 3], g: [f64; 3], b: [f64; 3], f: [f64; 3], df: [[f64; 2]; 3]) -> f64 {
    let (e12x, e12y) = (p[1][0] - p[0][0], p[1][1] - p[0][1]);
    let (e23x, e23y) = (p[2][0] - p[1][0], p[2][1] - p[1][1]);
    let (e31x, e31y) = (p[0][0] - p[2][0], p[0][1] - p[2][1]);

    let df12 = df[0][0] * e12x + df[0][1] * e12y;
    let df21 = -(df[1][0] * e12x + df[1][1] * e12y);
    let df23 = df[1][0] * e23x + df[1][1] * e23y;
    let df32 = -(df[2][0] * e23x + df[2][1] * e23y);
    let df31 = df[2][0] * e31x + df[2][1] * e31y;
    let df13 = -(df[0][0] * e31x + df[0][1] * e31y);

    let c3000 = f[0];
    let c2100 = (df12 + 3.0 * c3000) / 3.0;
    let c2010 = (df13 + 3.0 * c3000) / 3.0;
    let c0300 = f[1];
    let c1200 = (df21 + 3.0 * c0300) / 3.0;
    let c0210 = (df23 + 3.0 * c0300) / 3.0;
    let c0030 = f[2];
    let c1020 = (df31 + 3.0 * c0030) / 3.0;
    let c0120 = (df32 + 3.0 * c0030) / 3.0;

    let c2001 = (c2100 + c2010 + c3000) / 3.0;
    let c0201 = (c1200 + c0300 + c0210) / 3.0;
    let c0021 = (c1020 + c0120 + c0030) / 3.0;

    // C1 across each edge: the derivative towards the neighbour's centroid
    // is linear along the edge.
    let c0111 =
        (g[0] * (-c0300 + 3.0 * c0210 - 3.0 * c0120 + c0030) + (-c0300 + 2.0 * c0210 - c0120 + c0021 + c0201)) / 2.0;
    let c1011 =
        (g[1] * (-c0030 + 3.0 * c1020 - 3.0 * c2010 + c3000) + (-c0030 + 2.0 * c1020 - c2010 + c2001 + c0021)) / 2.0;
    let c1101 =
        (g[2] * (-c3000 + 3.0 * c2100 - 3.0 * c1200 + c0300) + (-c3000 + 2.0 * c2100 - c1200 + c2001 + c0201)) / 2.0;

    let c1002 = (c1101 + c1011 + c2001) / 3.0;
    let c0102 = (c1101 + c0111 + c0201) / 3.0;
    let c0012 = (c1011 + c0111 + c0021) / 3.0;
    let c0003 = (c1002 + c0102 + c0012) / 3.0;

    // Barycentric coordinates in the micro-triangle (one of b1..b3 is zero).
    let minval = b[0].min(b[1]).min(b[2]);
    let (b1, b2, b3, b4) = (b[0] - minval, b[1] - minval, b[2] - minval, 3.0 * minval);

    b1.powi(3) * c3000
        + 3.0 * b1 * b1 * b2 * c2100
        + 3.0 * b1 * b1 * b3 * c2010
        + 3.0 * b1 * b1 * b4 * c2001
        + 3.0 * b1 * b2 * b2 * c1200
        + 6.0 * b1 * b2 * b4 * c1101
        + 3.0 * b1 * b3 * b3 * c1020
        + 6.0 * b1 * b3 * b4 * c1011
        + 3.0 * b1 * b4 * b4 * c1002
        + b2.powi(3) * c0300
        + 3.0 * b2 * b2 * b3 * c0210
        + 3.0 * b2 * b2 * b4 * c0201
        + 3.0 * b2 * b3 * b3 * c0120
        + 6.0 * b2 * b3 * b4 * c0111
        + 3.0 * b2 * b4 * b4 * c0102
        + b3.powi(3) * c0030
        + 3.0 * b3 * b3 * b4 * c0021
        + 3.0 * b3 * b4 * b4 * c0012
        + b4.powi(3) * c0003
}

/// The element's weights on `[f0, f1, f2, ∂x f0, ∂y f0, ∂x f1, ∂y f1, ∂x f2, ∂y f2]`.
pub fn element_weights(p: [[f64; 2]; 3], g: [f64; 3], b: [f64; 3]) -> [f64; 9] {
    let mut w = [0.0; 9];
    for (j, wj) in w.iter_mut().enumerate() {
        let mut f = [0.0; 3];
        let mut df = [[0.0; 2]; 3];
        if j < 3 {
            f[j] = 1.0;
        } else {
            df[(j - 3) / 2][(j - 3) % 2] = 1.0;
        }
        *wj = evaluate(p, g, b, f, df);
    }
    w
}

/// A vertex gradient as a linear form in the sample values:
/// `∂x f_i = Σ wx·f_j`, `∂y f_i = Σ wy·f_j`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GradientStencil {
    /// One term per sample j: (j, wx, wy).
    pub terms: Vec<(usize, f64, f64)>,
}

/// Local estimator: for each vertex, a least-squares quadratic
/// `f_j − f_i ≈ gx·dx + gy·dy + ½hxx·dx² + hxy·dx·dy + ½hyy·dy²` over its
/// Delaunay neighbours (extended to the two-ring when the one-ring has fewer
/// than 8 vertices), weighted by 1/|d|², falling back to a plane fit and
/// then to a zero gradient when the neighbourhood is degenerate.
pub fn local_gradients(tri: &SampleTriangulation) -> Vec<GradientStencil> {
    (0..tri.len()).map(|i| local_gradient(tri, i)).collect()
}

fn local_gradient(tri: &SampleTriangulation, i: usize) -> GradientStencil {
    let mut nbrs: Vec<usize> = tri.vertex_neighbors[i].clone();
    if nbrs.len() < 8 {
        let mut ring2: Vec<usize> = nbrs
            .iter()
            .flat_map(|&j| tri.vertex_neighbors[j].iter().copied())
            .filter(|&k| k != i)
            .collect();
        ring2.extend_from_slice(&nbrs);
        ring2.sort_unstable();
        ring2.dedup();
        nbrs = ring2;
    }
    let pi = tri.points[i];
    // Scale-free: fit in coordinates divided by the mean neighbour distance.
    let dist: Vec<[f64; 2]> = nbrs
        .iter()
        .map(|&j| [tri.points[j][0] - pi[0], tri.points[j][1] - pi[1]])
        .collect();
    let h = dist.iter().map(|d| d[0].hypot(d[1])).sum::<f64>() / dist.len().max(1) as f64;
    for n_terms in [5usize, 2] {
        if let Some(stencil) = fit(&nbrs, &dist, h, n_terms, i) {
            return stencil;
        }
    }
    GradientStencil::default()
}

/// Weighted least squares on the first `n` monomials; returns the gradient
/// rows of the pseudo-inverse, or None if the normal matrix is ill-conditioned.
fn fit(nbrs: &[usize], dist: &[[f64; 2]], h: f64, n: usize, i: usize) -> Option<GradientStencil> {
    if nbrs.len() < n {
        return None;
    }
    let rows: Vec<([f64; 5], f64)> = dist
        .iter()
        .map(|d| {
            let (x, y) = (d[0] / h, d[1] / h);
            let w = 1.0 / (x * x + y * y);
            ([x, y, 0.5 * x * x, x * y, 0.5 * y * y], w)
        })
        .collect();
    let mut m = [[0.0; 5]; 5];
    for (a, w) in &rows {
        for r in 0..n {
            for c in 0..n {
                m[r][c] += w * a[r] * a[c];
            }
        }
    }
    let inv = invert_spd(&m, n)?;
    let mut terms = Vec::with_capacity(nbrs.len() + 1);
    let (mut sx, mut sy) = (0.0, 0.0);
    for (k, (a, w)) in rows.iter().enumerate() {
        let mut gx = 0.0;
        let mut gy = 0.0;
        for c in 0..n {
            gx += inv[0][c] * w * a[c];
            gy += inv[1][c] * w * a[c];
        }
        let (gx, gy) = (gx / h, gy / h);
        sx += gx;
        sy += gy;
        terms.push((nbrs[k], gx, gy));
    }
    terms.push((i, -sx, -sy));
    Some(GradientStencil { terms })
}

/// Inverse of the leading n×n block of a symmetric positive definite matrix
/// by Gauss–Jordan, or None when its reciprocal condition is below 1e-10.
fn invert_spd(m: &[[f64; 5]; 5], n: usize) -> Option<[[f64; 5]; 5]> {
    let mut a = *m;
    let mut inv = [[0.0; 5]; 5];
    for (r, row) in inv.iter_mut().enumerate().take(n) {
        row[r] = 1.0;
    }
    let scale = (0..n).map(|r| a[r][r].abs()).fold(0.0, f64::max);
    if scale <= 0.0 || !scale.is_finite() {
        return None;
    }
    for col in 0..n {
        let piv = (col..n).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].abs() < 1e-10 * scale {
            return None;
        }
        a.swap(col, piv);
        inv.swap(col, piv);
        let d = a[col][col];
        for c in 0..n {
            a[col][c] /= d;
            inv[col][c] /= d;
        }
        for r in 0..n {
            if r != col {
                let f = a[r][col];
                if f != 0.0 {
                    for c in 0..n {
                        a[r][c] -= f * a[col][c];
                        inv[r][c] -= f * inv[col][c];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// scipy's global gradient estimator as a linear system `A g = B f` over
/// the interleaved gradients `g = [∂x f_0, ∂y f_0, ∂x f_1, …]`.
///
/// For each vertex i and Delaunay neighbour j with edge e = p_j − p_i,
/// L = |e|: `A_ii += 4 e eᵀ / L³`, `A_ij = 2 e eᵀ / L³`,
/// `(B f)_i += 6 (f_j − f_i) e / L³`. This is exactly the stationarity
/// condition that scipy's Gauss–Seidel sweep iterates towards.
pub struct GlobalGradientSystem {
    /// Lower-triangle entries (row ≥ col) of the symmetric 2N×2N matrix A.
    pub a_lower: Vec<(usize, usize, f64)>,
    /// B as CSR rows over the samples (2N rows).
    pub b_rows: Vec<Vec<(usize, f64)>>,
}

impl GlobalGradientSystem {
    /// Assembles A and B from the triangulation's Delaunay edges.
    pub fn new(tri: &SampleTriangulation) -> Self {
        let n = tri.len();
        let mut a_lower = Vec::new();
        let mut b_rows = vec![Vec::new(); 2 * n];
        for i in 0..n {
            let mut q = [0.0; 3]; // xx, xy, yy
            let mut bx = Vec::new();
            let mut by = Vec::new();
            let (mut sx, mut sy) = (0.0, 0.0);
            for &j in &tri.vertex_neighbors[i] {
                let ex = tri.points[j][0] - tri.points[i][0];
                let ey = tri.points[j][1] - tri.points[i][1];
                let l = ex.hypot(ey);
                let l3 = l * l * l;
                q[0] += 4.0 * ex * ex / l3;
                q[1] += 4.0 * ex * ey / l3;
                q[2] += 4.0 * ey * ey / l3;
                if j < i {
                    a_lower.push((2 * i, 2 * j, 2.0 * ex * ex / l3));
                    a_lower.push((2 * i, 2 * j + 1, 2.0 * ex * ey / l3));
                    a_lower.push((2 * i + 1, 2 * j, 2.0 * ex * ey / l3));
                    a_lower.push((2 * i + 1, 2 * j + 1, 2.0 * ey * ey / l3));
                }
                bx.push((j, 6.0 * ex / l3));
                by.push((j, 6.0 * ey / l3));
                sx += 6.0 * ex / l3;
                sy += 6.0 * ey / l3;
            }
            a_lower.push((2 * i, 2 * i, q[0]));
            a_lower.push((2 * i + 1, 2 * i, q[1]));
            a_lower.push((2 * i + 1, 2 * i + 1, q[2]));
            bx.push((i, -sx));
            by.push((i, -sy));
            b_rows[2 * i] = bx;
            b_rows[2 * i + 1] = by;
        }
        Self { a_lower, b_rows }
    }
}

/// Vertex gradients of `ch` interleaved value channels (`values`: n × ch),
/// as `[∂x, ∂y]` per vertex and channel (n × ch). For inspection and for
/// the reference tests; reconstruction uses the compiled operator.
pub fn estimate_gradients(
    tri: &SampleTriangulation,
    estimator: super::GradientEstimator,
    values: &[f64],
    ch: usize,
) -> Result<Vec<[f64; 2]>, crate::PlanError> {
    let n = tri.len();
    let mut out = vec![[0.0; 2]; n * ch];
    match estimator {
        super::GradientEstimator::Local => {
            for (i, st) in local_gradients(tri).iter().enumerate() {
                for &(j, wx, wy) in &st.terms {
                    for c in 0..ch {
                        out[i * ch + c][0] += wx * values[j * ch + c];
                        out[i * ch + c][1] += wy * values[j * ch + c];
                    }
                }
            }
        }
        super::GradientEstimator::Global => {
            let sys = GlobalGradientSystem::new(tri);
            let order = super::sparse::reverse_cuthill_mckee(&tri.vertex_neighbors);
            let perm = order.iter().flat_map(|&v| [2 * v, 2 * v + 1]).collect();
            let factor = super::sparse::EnvelopeCholesky::factor(2 * n, &sys.a_lower, perm)?;
            let rhs = super::sparse::Csr::from_rows(n, sys.b_rows)?;
            let mut g = vec![0.0; 2 * n * ch];
            let mut scratch = vec![0.0; g.len()];
            rhs.mul_interleaved(values, ch, &mut g);
            factor.solve_interleaved(&mut g, ch, &mut scratch);
            for i in 0..n {
                for c in 0..ch {
                    out[i * ch + c] = [g[(2 * i) * ch + c], g[(2 * i + 1) * ch + c]];
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> SampleTriangulation {
        let mut pts = vec![];
        let mut s = 12345u64;
        for _ in 0..60 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let x = (s >> 11) as f64 / (1u64 << 53) as f64;
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let y = (s >> 11) as f64 / (1u64 << 53) as f64;
            pts.push([x * 10.0, y * 10.0]);
        }
        SampleTriangulation::new(&pts).unwrap()
    }

    #[test]
    fn element_reproduces_vertex_values_and_is_linear() {
        let t = tri();
        let p = t.triangles[0].map(|i| t.points[i]);
        let g = cross_direction_parameters(&t, 0);
        let f = [1.0, 2.0, -3.0];
        let df = [[0.1, 0.2], [-0.3, 0.4], [0.5, -0.6]];
        for k in 0..3 {
            let mut b = [0.0; 3];
            b[k] = 1.0;
            assert!((evaluate(p, g, b, f, df) - f[k]).abs() < 1e-12);
        }
        let b = [0.2, 0.3, 0.5];
        let w = element_weights(p, g, b);
        let lin = w[0] * f[0]
            + w[1] * f[1]
            + w[2] * f[2]
            + (0..3)
                .map(|k| w[3 + 2 * k] * df[k][0] + w[4 + 2 * k] * df[k][1])
                .sum::<f64>();
        assert!((lin - evaluate(p, g, b, f, df)).abs() < 1e-12);
    }

    #[test]
    fn element_reproduces_linear_functions_with_exact_gradients() {
        let t = tri();
        let lin = |q: [f64; 2]| 2.0 + 0.5 * q[0] - 1.5 * q[1];
        for tr in 0..t.triangles.len() {
            let p = t.triangles[tr].map(|i| t.points[i]);
            let g = cross_direction_parameters(&t, tr);
            let f = p.map(lin);
            let df = [[0.5, -1.5]; 3];
            let b = [0.1, 0.6, 0.3];
            let q = [
                b[0] * p[0][0] + b[1] * p[1][0] + b[2] * p[2][0],
                b[0] * p[0][1] + b[1] * p[1][1] + b[2] * p[2][1],
            ];
            assert!((evaluate(p, g, b, f, df) - lin(q)).abs() < 1e-10);
        }
    }

    #[test]
    fn local_gradients_are_exact_for_quadratics() {
        let t = tri();
        let quad = |q: [f64; 2]| 1.0 + 0.3 * q[0] - 0.2 * q[1] + 0.05 * q[0] * q[0] - 0.02 * q[0] * q[1];
        let grads = local_gradients(&t);
        for (i, st) in grads.iter().enumerate() {
            let gx: f64 = st.terms.iter().map(|&(j, wx, _)| wx * quad(t.points[j])).sum();
            let gy: f64 = st.terms.iter().map(|&(j, _, wy)| wy * quad(t.points[j])).sum();
            let p = t.points[i];
            assert!((gx - (0.3 + 0.1 * p[0] - 0.02 * p[1])).abs() < 1e-9, "vertex {i}");
            assert!((gy - (-0.2 - 0.02 * p[0])).abs() < 1e-9, "vertex {i}");
        }
    }

    #[test]
    fn constant_values_give_zero_gradients() {
        let t = tri();
        for st in local_gradients(&t) {
            let sx: f64 = st.terms.iter().map(|t| t.1).sum();
            let sy: f64 = st.terms.iter().map(|t| t.2).sum();
            assert!(sx.abs() < 1e-9 && sy.abs() < 1e-9);
        }
        let sys = GlobalGradientSystem::new(&t);
        for row in sys.b_rows {
            assert!(row.iter().map(|t| t.1).sum::<f64>().abs() < 1e-9);
        }
    }
}
