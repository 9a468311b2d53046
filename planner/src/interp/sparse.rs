//! Small sparse linear algebra: CSR matrices and an envelope (skyline)
//! Cholesky factorisation with reverse Cuthill–McKee ordering, enough for
//! the global gradient system of a triangulation (planar graph, so the
//! envelope after RCM stays near O(N^1.5)).

use crate::PlanError;

/// Compressed sparse rows.
///
/// Invariant, checked by the only constructor ([`Csr::from_rows`]): every
/// column index is `< n_cols` and fits in `u32`. The operator's AVX2 row
/// kernel reads its inputs unchecked by these indices and relies on it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Csr {
    pub(crate) n_cols: usize,
    pub(crate) row_ptr: Vec<usize>,
    pub(crate) cols: Vec<u32>,
    pub(crate) vals: Vec<f64>,
}

impl Csr {
    /// Builds from rows of (column, value); entries of a row with the same
    /// column are summed and exact zeros dropped. A column outside
    /// `0..n_cols` (or beyond `u32`) is an error naming the row.
    pub fn from_rows(n_cols: usize, rows: impl IntoIterator<Item = Vec<(usize, f64)>>) -> Result<Self, PlanError> {
        if n_cols > u32::MAX as usize + 1 {
            return Err(PlanError::InvalidArgument(format!(
                "sparse matrix of {n_cols} columns: column indices are 32-bit"
            )));
        }
        let mut m = Csr {
            n_cols,
            row_ptr: vec![0],
            ..Default::default()
        };
        for (r, mut row) in rows.into_iter().enumerate() {
            if let Some(&(c, _)) = row.iter().find(|e| e.0 >= n_cols) {
                return Err(PlanError::InvalidArgument(format!(
                    "sparse matrix row {r}: column {c} outside 0..{n_cols}"
                )));
            }
            row.sort_by_key(|e| e.0);
            let mut k = 0;
            while k < row.len() {
                let c = row[k].0;
                let mut v = 0.0;
                while k < row.len() && row[k].0 == c {
                    v += row[k].1;
                    k += 1;
                }
                if v != 0.0 {
                    m.cols.push(c as u32);
                    m.vals.push(v);
                }
            }
            m.row_ptr.push(m.cols.len());
        }
        Ok(m)
    }

    /// Columns (every index `< n_cols`).
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Number of stored non-zeros.
    pub fn nnz(&self) -> usize {
        self.cols.len()
    }

    /// Row `r` as (column indices, values), columns ascending.
    pub fn row(&self, r: usize) -> (&[u32], &[f64]) {
        let (a, b) = (self.row_ptr[r], self.row_ptr[r + 1]);
        (&self.cols[a..b], &self.vals[a..b])
    }

    /// The rows `rows` (in that order, repeats allowed) as a matrix of
    /// their own; `None` if a row is out of range.
    pub fn select_rows(&self, rows: &[usize]) -> Option<Csr> {
        let mut m = Csr {
            n_cols: self.n_cols,
            row_ptr: Vec::with_capacity(rows.len() + 1),
            ..Default::default()
        };
        m.row_ptr.push(0);
        for &r in rows {
            if r >= self.n_rows() {
                return None;
            }
            let (cols, vals) = self.row(r);
            m.cols.extend_from_slice(cols);
            m.vals.extend_from_slice(vals);
            m.row_ptr.push(m.cols.len());
        }
        Some(m)
    }

    /// y = M x for `ch` interleaved channels (x: n_cols × ch, y: n_rows × ch).
    pub fn mul_interleaved(&self, x: &[f64], ch: usize, y: &mut [f64]) {
        for r in 0..self.n_rows() {
            let (cols, vals) = self.row(r);
            let out = &mut y[r * ch..(r + 1) * ch];
            out.fill(0.0);
            for (&c, &w) in cols.iter().zip(vals) {
                let xs = &x[c as usize * ch..(c as usize + 1) * ch];
                for (o, &xv) in out.iter_mut().zip(xs) {
                    *o += w * xv;
                }
            }
        }
    }
}

/// Cholesky factor of a symmetric positive definite matrix in envelope
/// storage, after a symmetric permutation.
#[derive(Debug, Clone)]
pub struct EnvelopeCholesky {
    n: usize,
    /// `perm[new] = old`.
    perm: Vec<usize>,
    /// First stored column of each (permuted) row.
    first: Vec<usize>,
    /// Start of each row's storage in `l` (row i holds columns first[i]..=i).
    start: Vec<usize>,
    l: Vec<f64>,
}

impl EnvelopeCholesky {
    /// Factorises the matrix given by its lower-triangle entries (row ≥ col,
    /// duplicates summed) with the given symmetric permutation.
    pub fn factor(n: usize, lower: &[(usize, usize, f64)], perm: Vec<usize>) -> Result<Self, PlanError> {
        let mut inv = vec![0; n];
        for (new, &old) in perm.iter().enumerate() {
            inv[old] = new;
        }
        let mut first: Vec<usize> = (0..n).collect();
        let entries: Vec<(usize, usize, f64)> = lower
            .iter()
            .map(|&(r, c, v)| {
                let (a, b) = (inv[r], inv[c]);
                (a.max(b), a.min(b), v)
            })
            .collect();
        for &(r, c, _) in &entries {
            first[r] = first[r].min(c);
        }
        let mut start = Vec::with_capacity(n + 1);
        let mut total = 0;
        for (i, &f) in first.iter().enumerate() {
            start.push(total);
            total += i - f + 1;
        }
        start.push(total);
        let mut l = vec![0.0; total];
        for &(r, c, v) in &entries {
            l[start[r] + c - first[r]] += v;
        }
        for i in 0..n {
            let (fi, si) = (first[i], start[i]);
            for j in fi..i {
                let (fj, sj) = (first[j], start[j]);
                let k0 = fi.max(fj);
                let mut s = l[si + j - fi];
                for k in k0..j {
                    s -= l[si + k - fi] * l[sj + k - fj];
                }
                l[si + j - fi] = s / l[sj + j - fj];
            }
            let mut d = l[si + i - fi];
            for k in fi..i {
                d -= l[si + k - fi] * l[si + k - fi];
            }
            if d.is_nan() || d <= 1e-300 {
                return Err(PlanError::Interpolation(format!(
                    "gradient system is not positive definite at unknown {} (a sample with degenerate neighbourhood)",
                    perm[i]
                )));
            }
            l[si + i - fi] = d.sqrt();
        }
        Ok(Self {
            n,
            perm,
            first,
            start,
            l,
        })
    }

    /// Number of stored factor entries.
    pub fn stored(&self) -> usize {
        self.l.len()
    }

    /// Solves A x = b in place for `ch` interleaved right-hand sides;
    /// `scratch` must hold n × ch values.
    pub fn solve_interleaved(&self, b: &mut [f64], ch: usize, scratch: &mut [f64]) {
        let n = self.n;
        for (new, &old) in self.perm.iter().enumerate() {
            scratch[new * ch..(new + 1) * ch].copy_from_slice(&b[old * ch..(old + 1) * ch]);
        }
        let y = scratch;
        for i in 0..n {
            let (fi, si) = (self.first[i], self.start[i]);
            for k in fi..i {
                let w = self.l[si + k - fi];
                for c in 0..ch {
                    y[i * ch + c] -= w * y[k * ch + c];
                }
            }
            let d = self.l[si + i - fi];
            for c in 0..ch {
                y[i * ch + c] /= d;
            }
        }
        for i in (0..n).rev() {
            let (fi, si) = (self.first[i], self.start[i]);
            let d = self.l[si + i - fi];
            for c in 0..ch {
                y[i * ch + c] /= d;
            }
            for k in fi..i {
                let w = self.l[si + k - fi];
                for c in 0..ch {
                    y[k * ch + c] -= w * y[i * ch + c];
                }
            }
        }
        for (new, &old) in self.perm.iter().enumerate() {
            b[old * ch..(old + 1) * ch].copy_from_slice(&y[new * ch..(new + 1) * ch]);
        }
    }
}

/// Reverse Cuthill–McKee ordering of a graph given by adjacency lists,
/// each component started from a minimum-degree vertex.
pub fn reverse_cuthill_mckee(adj: &[Vec<usize>]) -> Vec<usize> {
    let n = adj.len();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut by_degree: Vec<usize> = (0..n).collect();
    by_degree.sort_by_key(|&v| (adj[v].len(), v));
    for &s in &by_degree {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut head = order.len();
        order.push(s);
        while head < order.len() {
            let v = order[head];
            head += 1;
            let mut next: Vec<usize> = adj[v].iter().copied().filter(|&u| !seen[u]).collect();
            next.sort_by_key(|&u| (adj[u].len(), u));
            for u in next {
                seen[u] = true;
                order.push(u);
            }
        }
    }
    order.reverse();
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_cholesky_solves_a_laplacian_system() {
        // 1D Laplacian + identity on a path of 6 nodes, scrambled order.
        let n = 6;
        let mut lower = vec![];
        let mut adj = vec![vec![]; n];
        let map = [3, 0, 5, 1, 4, 2];
        for i in 0..n {
            lower.push((map[i], map[i], 3.0));
            if i + 1 < n {
                let (a, b) = (map[i], map[i + 1]);
                lower.push((a.max(b), a.min(b), -1.0));
                adj[a].push(b);
                adj[b].push(a);
            }
        }
        let perm = reverse_cuthill_mckee(&adj);
        let f = EnvelopeCholesky::factor(n, &lower, perm).unwrap();
        assert!(f.stored() <= 2 * n, "RCM keeps a path banded");
        let x_true: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
        let mut b = vec![0.0; n];
        for &(r, c, v) in &lower {
            b[r] += v * x_true[c];
            if r != c {
                b[c] += v * x_true[r];
            }
        }
        let mut scratch = vec![0.0; n];
        f.solve_interleaved(&mut b, 1, &mut scratch);
        for i in 0..n {
            assert!((b[i] - x_true[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn indefinite_matrix_is_an_error() {
        let lower = [(0, 0, 1.0), (1, 0, 2.0), (1, 1, 1.0)];
        assert!(EnvelopeCholesky::factor(2, &lower, vec![0, 1]).is_err());
    }

    #[test]
    fn csr_sums_duplicates() {
        let m = Csr::from_rows(3, vec![vec![(2, 1.0), (0, 1.0), (2, 2.0)], vec![(1, 0.0)]]).unwrap();
        assert_eq!(m.row(0), (&[0u32, 2][..], &[1.0, 3.0][..]));
        assert_eq!(m.row(1).0.len(), 0);
    }

    #[test]
    fn csr_refuses_columns_outside_its_width() {
        let e = Csr::from_rows(3, vec![vec![(0, 1.0)], vec![(3, 1.0)]]).unwrap_err();
        assert!(e.to_string().contains("row 1: column 3 outside 0..3"), "{e}");
    }
}
