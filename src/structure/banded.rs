//! Banded LU factorisation with partial pivoting (the scheme of LAPACK's `dgbtrf`/`dgbtrs`,
//! Golub & Van Loan Algorithm 4.3.5 with row interchanges), for the beam tangent, whose half-
//! bandwidth is small. Storage and pivots are allocated once; factor and solve never allocate.

/// A square band matrix of order `n` with `kl` sub- and `ku` super-diagonals, with room for the
/// `kl` extra super-diagonals that pivoting fills in.
#[derive(Debug, Clone)]
pub struct BandedMatrix {
    n: usize,
    kl: usize,
    ku: usize,
    width: usize,
    data: Vec<f64>,
    pivots: Vec<usize>,
}

impl BandedMatrix {
    /// A zero matrix of order `n` with half-bandwidths `kl` (below) and `ku` (above).
    pub fn new(n: usize, kl: usize, ku: usize) -> Self {
        let width = 2 * kl + ku + 1;
        Self {
            n,
            kl,
            ku,
            width,
            data: vec![0.0; n * width],
            pivots: vec![0; n],
        }
    }
    pub fn order(&self) -> usize {
        self.n
    }
    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        self.data.iter_mut().for_each(|x| *x = 0.0);
    }
    #[inline]
    fn slot(&self, i: usize, j: usize) -> usize {
        debug_assert!(j + self.kl >= i && j <= i + self.kl + self.ku);
        i * self.width + (j + self.kl - i)
    }
    /// Whether `(i, j)` lies inside the original band.
    #[inline]
    pub fn in_band(&self, i: usize, j: usize) -> bool {
        j + self.kl >= i && j <= i + self.ku
    }
    /// Adds `value` to entry `(i, j)`, which must lie in the band.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, value: f64) {
        let s = self.slot(i, j);
        self.data[s] += value;
    }
    /// Entry `(i, j)` (zero outside the band); meaningful before factorisation.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        if self.in_band(i, j) {
            self.data[self.slot(i, j)]
        } else {
            0.0
        }
    }
    /// Factorises in place. Returns `Err(k)` when pivot column `k` is zero or not finite.
    pub fn factor(&mut self) -> Result<(), usize> {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        for k in 0..n {
            let last_row = (k + kl).min(n - 1);
            let last_col = (k + kl + ku).min(n - 1);
            let mut p = k;
            let mut best = self.data[self.slot(k, k)].abs();
            for i in k + 1..=last_row {
                let v = self.data[self.slot(i, k)].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            if best == 0.0 || !best.is_finite() {
                return Err(k);
            }
            self.pivots[k] = p;
            if p != k {
                for j in k..=last_col {
                    let (a, b) = (self.slot(k, j), self.slot(p, j));
                    self.data.swap(a, b);
                }
            }
            let pivot = self.data[self.slot(k, k)];
            for i in k + 1..=last_row {
                let sik = self.slot(i, k);
                let l = self.data[sik] / pivot;
                self.data[sik] = l;
                if l != 0.0 && last_col > k {
                    // Rows are stored column-contiguous, and row k lies before row i without
                    // overlap ((i − k)(width − 1) ≥ kl + ku), so this is an axpy on two slices.
                    let len = last_col - k;
                    let rk = self.slot(k, k + 1);
                    let ri = self.slot(i, k + 1);
                    let (head, tail) = self.data.split_at_mut(ri);
                    for (x, y) in tail[..len].iter_mut().zip(&head[rk..rk + len]) {
                        *x -= l * y;
                    }
                }
            }
        }
        Ok(())
    }
    /// Solves `A x = b` in place after [`factor`](Self::factor).
    pub fn solve(&self, b: &mut [f64]) {
        let (n, kl, ku, w) = (self.n, self.kl, self.ku, self.width);
        // Forward: the row interchanges and multipliers in the order they were made. The
        // multiplier of row i in column k sits at slot(i, k) = i w + k + kl − i.
        for k in 0..n {
            let p = self.pivots[k];
            if p != k {
                b.swap(k, p);
            }
            let bk = b[k];
            if bk != 0.0 {
                let last = (k + kl).min(n - 1);
                for (i, bi) in b.iter_mut().enumerate().take(last + 1).skip(k + 1) {
                    *bi -= self.data[i * (w - 1) + k + kl] * bk;
                }
            }
        }
        // Backward: row k of U holds columns k..=k+kl+ku contiguously from slot(k, k).
        for k in (0..n).rev() {
            let start = k * w + kl;
            let len = (kl + ku).min(n - 1 - k);
            let row = &self.data[start..start + len + 1];
            let tail = &b[k + 1..k + 1 + len];
            let mut s = b[k];
            for (a, x) in row[1..].iter().zip(tail) {
                s -= a * x;
            }
            b[k] = s / row[0];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random-looking band system solved against a dense reference (`faer` LU).
    #[test]
    fn matches_dense_solution_with_pivoting() {
        let (n, kl, ku) = (30, 4, 3);
        let mut band = BandedMatrix::new(n, kl, ku);
        let mut dense = faer::Mat::<f64>::zeros(n, n);
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        for i in 0..n {
            for j in 0..n {
                if band.in_band(i, j) {
                    // Small diagonal so that pivoting is needed.
                    let v = rnd() + if i == j { 0.01 } else { 0.0 };
                    band.add(i, j, v);
                    dense[(i, j)] = v;
                }
            }
        }
        let rhs: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut x = rhs.clone();
        band.factor().expect("non-singular");
        band.solve(&mut x);
        for i in 0..n {
            let ax: f64 = (0..n).map(|j| dense[(i, j)] * x[j]).sum();
            assert!((ax - rhs[i]).abs() < 1e-10, "row {i}: {ax} vs {}", rhs[i]);
        }
    }
}
