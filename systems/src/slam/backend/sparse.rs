//! A block-sparse Cholesky solver for the normal equations of a pose graph: symmetric positive
//! definite systems made of 3 x 3 blocks (one block row per pose), eliminated in minimum-degree
//! order (the next pivot is always the remaining pose with the fewest neighbours, ties to the
//! lower index), so a chain with a few loops fills in little.
//!
//! Hand-written rather than taken from a crate: the sparse crates with a Cholesky either pick
//! SIMD kernels at run time (faer: results then depend on the CPU, and rove's runs must be
//! identical across machines) or are LGPL (sprs-ldl). Everything here is plain `f64` arithmetic
//! in a fixed order: the same system gives the same bits on every machine and thread count.

#![allow(
    clippy::needless_range_loop,
    reason = "3 x 3 block arithmetic reads clearest with indices"
)]

use std::collections::{BTreeMap, BTreeSet};

/// A 3 x 3 block, row-major.
pub type Block = [[f64; 3]; 3];

/// The zero block.
pub const ZERO: Block = [[0.0; 3]; 3];

fn add(a: &mut Block, b: &Block) {
    for r in 0..3 {
        for c in 0..3 {
            a[r][c] += b[r][c];
        }
    }
}

fn transpose(a: &Block) -> Block {
    let mut t = ZERO;
    for r in 0..3 {
        for c in 0..3 {
            t[c][r] = a[r][c];
        }
    }
    t
}

fn mul(a: &Block, b: &Block) -> Block {
    let mut m = ZERO;
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
    m
}

fn mul_vec(a: &Block, v: &[f64; 3]) -> [f64; 3] {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

/// Lower Cholesky factor of a symmetric 3 x 3 block; `None` when not positive definite.
fn chol3(a: &Block) -> Option<Block> {
    let mut l = ZERO;
    for j in 0..3 {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= 1e-300 {
            return None;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..3 {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / l[j][j];
        }
    }
    Some(l)
}

/// Solves `L y = b` for lower-triangular `L`.
fn forward(l: &Block, b: &[f64; 3]) -> [f64; 3] {
    let y0 = b[0] / l[0][0];
    let y1 = (b[1] - l[1][0] * y0) / l[1][1];
    let y2 = (b[2] - l[2][0] * y0 - l[2][1] * y1) / l[2][2];
    [y0, y1, y2]
}

/// Solves `L^T x = y` for lower-triangular `L`.
fn backward(l: &Block, y: &[f64; 3]) -> [f64; 3] {
    let x2 = y[2] / l[2][2];
    let x1 = (y[1] - l[2][1] * x2) / l[1][1];
    let x0 = (y[0] - l[1][0] * x1 - l[2][0] * x2) / l[0][0];
    [x0, x1, x2]
}

/// `M L^-T` for lower-triangular `L` (each row of `M` solved against `L`).
fn times_inverse_transpose(m: &Block, l: &Block) -> Block {
    let mut out = ZERO;
    for r in 0..3 {
        out[r] = forward(l, &m[r]);
    }
    out
}

/// One elimination step of the factor: the pivot, its diagonal factor `L_vv` and `L_uv` of its
/// remaining neighbours `u`.
type Step = (usize, Block, Vec<(usize, Block)>);

/// A symmetric block matrix being assembled: diagonal blocks and the blocks above the diagonal.
#[derive(Clone, Debug, Default)]
pub struct BlockSystem {
    diagonal: Vec<Block>,
    /// `(i, j)` with `i < j`: the block at block row `i`, column `j`.
    upper: BTreeMap<(usize, usize), Block>,
}

/// The factor could not be computed: the matrix is not positive definite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the system is not positive definite (pivot block {0})")]
pub struct NotPositiveDefinite(pub usize);

impl BlockSystem {
    /// A zero system of `n` block rows.
    pub fn new(n: usize) -> Self {
        Self {
            diagonal: vec![ZERO; n],
            upper: BTreeMap::new(),
        }
    }

    /// Number of block rows.
    pub fn len(&self) -> usize {
        self.diagonal.len()
    }

    /// True for a system of no blocks.
    pub fn is_empty(&self) -> bool {
        self.diagonal.is_empty()
    }

    /// Adds `block` at block row `i`, column `j` (and its transpose at `(j, i)`).
    pub fn add(&mut self, i: usize, j: usize, block: &Block) {
        if i == j {
            add(&mut self.diagonal[i], block);
        } else if i < j {
            add(self.upper.entry((i, j)).or_insert(ZERO), block);
        } else {
            add(self.upper.entry((j, i)).or_insert(ZERO), &transpose(block));
        }
    }

    /// The diagonal block `i`.
    pub fn diagonal(&self, i: usize) -> &Block {
        &self.diagonal[i]
    }

    /// Adds `lambda * diag(A)` to the diagonal (Levenberg-Marquardt damping, Marquardt's scaling).
    pub fn damp(&mut self, lambda: f64) {
        for d in &mut self.diagonal {
            for k in 0..3 {
                d[k][k] += lambda * d[k][k].max(1e-9);
            }
        }
    }

    /// Solves `A x = b` (`b` as one `[f64; 3]` per block row) by a block Cholesky
    /// factorisation in minimum-degree order.
    pub fn solve(&self, b: &[[f64; 3]]) -> Result<Vec<[f64; 3]>, NotPositiveDefinite> {
        let n = self.len();
        assert_eq!(b.len(), n, "one right-hand side block per block row");
        // The remaining matrix as neighbour maps: blocks[i][j] = A_ij for every neighbour j of
        // i (both ways round, so each is the other's transpose).
        let mut diagonal = self.diagonal.clone();
        let mut blocks: Vec<BTreeMap<usize, Block>> = vec![BTreeMap::new(); n];
        for (&(i, j), block) in &self.upper {
            blocks[i].insert(j, *block);
            blocks[j].insert(i, transpose(block));
        }
        let mut by_degree: BTreeSet<(usize, usize)> =
            (0..n).map(|i| (blocks[i].len(), i)).collect();
        // The factor, step by step: the pivot, its diagonal factor and L_uv of its neighbours.
        let mut steps: Vec<Step> = Vec::with_capacity(n);
        while let Some((_, v)) = by_degree.pop_first() {
            let lvv = chol3(&diagonal[v]).ok_or(NotPositiveDefinite(v))?;
            let neighbours = std::mem::take(&mut blocks[v]);
            let column: Vec<(usize, Block)> = neighbours
                .iter()
                .map(|(&u, a_vu)| (u, times_inverse_transpose(&transpose(a_vu), &lvv)))
                .collect();
            for &(u, _) in &column {
                by_degree.remove(&(blocks[u].len(), u));
                blocks[u].remove(&v);
            }
            // The Schur complement: A_uw -= L_uv L_wv^T for every pair of neighbours.
            for (a, (u, l_uv)) in column.iter().enumerate() {
                let d = mul(l_uv, &transpose(l_uv));
                for r in 0..3 {
                    for c in 0..3 {
                        diagonal[*u][r][c] -= d[r][c];
                    }
                }
                for (w, l_wv) in &column[a + 1..] {
                    let m = mul(l_uv, &transpose(l_wv));
                    let entry = blocks[*u].entry(*w).or_insert(ZERO);
                    for r in 0..3 {
                        for c in 0..3 {
                            entry[r][c] -= m[r][c];
                        }
                    }
                    let entry = blocks[*w].entry(*u).or_insert(ZERO);
                    for r in 0..3 {
                        for c in 0..3 {
                            entry[r][c] -= m[c][r];
                        }
                    }
                }
            }
            for &(u, _) in &column {
                by_degree.insert((blocks[u].len(), u));
            }
            steps.push((v, lvv, column));
        }
        // L y = b, then L^T x = y, in elimination order.
        let mut y: Vec<[f64; 3]> = b.to_vec();
        for (v, lvv, column) in &steps {
            let yv = forward(lvv, &y[*v]);
            y[*v] = yv;
            for (u, l_uv) in column {
                let d = mul_vec(l_uv, &yv);
                for k in 0..3 {
                    y[*u][k] -= d[k];
                }
            }
        }
        let mut x = y;
        for (v, lvv, column) in steps.iter().rev() {
            let mut rhs = x[*v];
            for (u, l_uv) in column {
                let d = mul_vec(&transpose(l_uv), &x[*u]);
                for k in 0..3 {
                    rhs[k] -= d[k];
                }
            }
            x[*v] = backward(lvv, &rhs);
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense reference solve by Gaussian elimination.
    fn dense_solve(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut m: Vec<Vec<f64>> = a.to_vec();
        let mut x = b.to_vec();
        for k in 0..n {
            let p = (k..n)
                .max_by(|&i, &j| m[i][k].abs().total_cmp(&m[j][k].abs()))
                .expect("rows");
            m.swap(k, p);
            x.swap(k, p);
            for i in k + 1..n {
                let f = m[i][k] / m[k][k];
                for j in k..n {
                    m[i][j] -= f * m[k][j];
                }
                x[i] -= f * x[k];
            }
        }
        for k in (0..n).rev() {
            let s: f64 = (k + 1..n).map(|j| m[k][j] * x[j]).sum();
            x[k] = (x[k] - s) / m[k][k];
        }
        x
    }

    #[test]
    fn a_ring_of_blocks_solves_like_the_dense_matrix() {
        // A ring of 12 poses (a chain with one loop), each block a fixed SPD pattern.
        let n = 12;
        let mut sys = BlockSystem::new(n);
        let mut dense = vec![vec![0.0; 3 * n]; 3 * n];
        let mut put = |sys: &mut BlockSystem, i: usize, j: usize, blk: Block| {
            sys.add(i, j, &blk);
            for r in 0..3 {
                for c in 0..3 {
                    dense[3 * i + r][3 * j + c] += blk[r][c];
                    if i != j {
                        dense[3 * j + c][3 * i + r] += blk[r][c];
                    }
                }
            }
        };
        for i in 0..n {
            let j = (i + 1) % n;
            let w = 1.0 + i as f64 * 0.1;
            let off: Block = [[-w, 0.1, 0.0], [0.0, -w, 0.2], [0.05, 0.0, -0.5 * w]];
            put(&mut sys, i, j, off);
            let d: Block = [
                [2.5 * w + 1.0, 0.1, 0.0],
                [0.1, 2.5 * w + 1.0, 0.0],
                [0.0, 0.0, 1.5 * w + 1.0],
            ];
            put(&mut sys, i, i, d);
        }
        // Make it diagonally dominant (SPD) whatever the neighbours added.
        for i in 0..n {
            let extra: Block = [[3.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 3.0]];
            put(&mut sys, i, i, extra);
        }
        let b: Vec<[f64; 3]> = (0..n)
            .map(|i| [i as f64, 1.0 - i as f64 * 0.5, (i % 3) as f64])
            .collect();
        let x = sys.solve(&b).expect("SPD");
        let flat_b: Vec<f64> = b.iter().flatten().copied().collect();
        let reference = dense_solve(&dense, &flat_b);
        for (k, (got, want)) in x.iter().flatten().zip(&reference).enumerate() {
            assert!((got - want).abs() < 1e-9, "entry {k}: {got} vs {want}");
        }
    }

    #[test]
    fn an_indefinite_system_is_an_error() {
        let mut sys = BlockSystem::new(2);
        sys.add(0, 0, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]);
        sys.add(1, 1, &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert!(sys.solve(&[[0.0; 3]; 2]).is_err());
    }
}
