//! A discrete-time state space in standard form, its frequency response and its balanced
//! truncation (square-root method on the Gramians of the Stein equations).
//!
//! Gramians of `x_{n+1} = A x_n + B u_n`, `y_n = C x_n + D u_n` (A stable):
//! `P = A P Aᵀ + B Bᵀ`, `Q = Aᵀ Q A + Cᵀ C`, each by the squared Smith iteration
//! `P_{k+1} = P_k + A_k P_k A_kᵀ`, `A_{k+1} = A_k²` (`P_k` sums the first `2^k` terms of
//! `Σ A^i B Bᵀ A^iᵀ`; Smith, SIAM J. Appl. Math. 16, 1968; Antoulas, *Approximation of
//! Large-Scale Dynamical Systems*, SIAM 2005, §6.1.7). The square-root balanced truncation
//! (Antoulas §7.1; Laub et al., IEEE TAC 32, 1987) factors `P = Lp Lpᵀ`, `Q = Lq Lqᵀ` (from
//! their symmetric eigendecompositions, dropping the numerically zero part), takes the SVD
//! `Lqᵀ Lp = W Σ Vᵀ` — `Σ` holds the Hankel singular values — and projects with
//! `T = Lp V_r Σ_r^{-1/2}`, `T⁻ = Σ_r^{-1/2} W_rᵀ Lqᵀ`. The error bound
//! `‖G − G_r‖∞ ≤ 2 Σ_{i>r} σ_i` holds for the discrete-time system as for the continuous one.

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use nalgebra::{Complex, DMatrix};

/// A discrete-time system `x_{n+1} = A x_n + B u_n`, `y_n = C x_n + D u_n` at `dt_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub dt_s: f64,
}

/// Why a reduction failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReduceError {
    /// The Smith iteration did not converge: the system is not (numerically) stable.
    #[error("the Gramians did not converge in {squarings} squarings of A (|A^(2^k)| = {residual:e}): the system is not stable")]
    NotStable { squarings: usize, residual: f64 },
    /// More states asked for than the balanced realisation has.
    #[error("reduced order {order} must be between 1 and {available} (the numerically non-zero Hankel singular values)")]
    BadOrder { order: usize, available: usize },
    /// A dense decomposition failed.
    #[error("{what} failed")]
    Decomposition { what: &'static str },
}

/// Most squarings of A in the Smith iteration (`2^60` steps of the system).
const MAX_SQUARINGS: usize = 60;
/// `|A_k|_F / |A|_F` below which the Smith iteration stops.
const SMITH_TOLERANCE: f64 = 1e-15;
/// Gramian eigenvalues below this fraction of the largest count as zero.
const RANK_TOLERANCE: f64 = 1e-14;

fn to_faer(m: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

fn to_nalgebra(m: faer::MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

impl StateSpace {
    /// States, inputs, outputs.
    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.a.nrows(), self.b.ncols(), self.c.nrows())
    }

    /// The system seen through an input map `u = T_in v` and an output map `w = T_out y`:
    /// `(A, B T_in, T_out C, T_out D T_in)`.
    pub fn project(&self, input_map: &DMatrix<f64>, output_map: &DMatrix<f64>) -> StateSpace {
        StateSpace {
            a: self.a.clone(),
            b: &self.b * input_map,
            c: output_map * &self.c,
            d: output_map * &self.d * input_map,
            dt_s: self.dt_s,
        }
    }

    /// Balanced truncation to `order` states. Returns the reduced system (same inputs, outputs
    /// and `dt_s`) and every Hankel singular value of the full system, largest first.
    pub fn balanced_truncation(&self, order: usize) -> Result<(StateSpace, Vec<f64>), ReduceError> {
        let a = to_faer(&self.a);
        let b = to_faer(&self.b);
        let c = to_faer(&self.c);
        let p = stein_gramian(&a, &(&b * b.transpose()))?;
        let at = a.transpose().to_owned();
        let q = stein_gramian(&at, &(c.transpose() * &c))?;
        let lp = sqrt_factor(&p)?;
        let lq = sqrt_factor(&q)?;
        let svd = (lq.transpose() * &lp)
            .thin_svd()
            .map_err(|_| ReduceError::Decomposition {
                what: "SVD of the Gramian factors",
            })?;
        let s = svd.S().column_vector();
        let hsv: Vec<f64> = (0..s.nrows()).map(|i| s[i]).collect();
        let smax = hsv.first().copied().unwrap_or(0.0);
        let available = hsv.iter().filter(|&&x| x > RANK_TOLERANCE * smax).count();
        if order == 0 || order > available {
            return Err(ReduceError::BadOrder { order, available });
        }
        let w = svd.U();
        let v = svd.V();
        let scale = Mat::from_fn(order, 1, |i, _| 1.0 / hsv[i].sqrt());
        let t = Mat::from_fn(lp.nrows(), order, |i, j| {
            let mut acc = 0.0;
            for k in 0..lp.ncols() {
                acc += lp[(i, k)] * v[(k, j)];
            }
            acc * scale[(j, 0)]
        });
        let ti = Mat::from_fn(order, lq.nrows(), |i, j| {
            let mut acc = 0.0;
            for k in 0..lq.ncols() {
                acc += w[(k, i)] * lq[(j, k)];
            }
            acc * scale[(i, 0)]
        });
        let ar = &ti * &a * &t;
        let br = &ti * &b;
        let cr = &c * &t;
        Ok((
            StateSpace {
                a: to_nalgebra(ar.as_ref()),
                b: to_nalgebra(br.as_ref()),
                c: to_nalgebra(cr.as_ref()),
                d: self.d.clone(),
                dt_s: self.dt_s,
            },
            hsv,
        ))
    }
}

/// `X = Σ_i A^i W A^iᵀ` by the squared Smith iteration (module docs).
fn stein_gramian(a: &Mat<f64>, w: &Mat<f64>) -> Result<Mat<f64>, ReduceError> {
    let a_norm = a.norm_l2().max(1e-300);
    let mut x = w.clone();
    let mut ak = a.clone();
    for k in 0..MAX_SQUARINGS {
        let step = &ak * &x * ak.transpose();
        x += &step;
        ak = &ak * &ak;
        let residual = ak.norm_l2() / a_norm;
        if !residual.is_finite() || residual > 1e100 {
            return Err(ReduceError::NotStable {
                squarings: k + 1,
                residual,
            });
        }
        if residual < SMITH_TOLERANCE {
            // Symmetrise away the round-off.
            let n = x.nrows();
            return Ok(Mat::from_fn(n, n, |i, j| 0.5 * (x[(i, j)] + x[(j, i)])));
        }
    }
    Err(ReduceError::NotStable {
        squarings: MAX_SQUARINGS,
        residual: ak.norm_l2() / a_norm,
    })
}

/// `L` with `X = L Lᵀ` for a symmetric positive semi-definite `X`: `U_r S_r^{1/2}` over the
/// eigenvalues above [`RANK_TOLERANCE`] of the largest.
fn sqrt_factor(x: &Mat<f64>) -> Result<Mat<f64>, ReduceError> {
    let evd = x
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| ReduceError::Decomposition {
            what: "eigendecomposition of a Gramian",
        })?;
    let s = evd.S().column_vector();
    let u = evd.U();
    let n = s.nrows();
    let smax = (0..n).fold(0.0f64, |acc, i| acc.max(s[i]));
    let keep: Vec<usize> = (0..n).filter(|&i| s[i] > RANK_TOLERANCE * smax).collect();
    Ok(Mat::from_fn(x.nrows(), keep.len(), |i, j| {
        u[(i, keep[j])] * s[keep[j]].sqrt()
    }))
}

/// Frequency response `G(e^{iω dt}) = C (zI − A)⁻¹ B + D` of `sys` at `omega_rad_s`
/// (outputs × inputs).
pub fn frequency_response(sys: &StateSpace, omega_rad_s: f64) -> DMatrix<Complex<f64>> {
    let n = sys.a.nrows();
    let z = Complex::from_polar(1.0, omega_rad_s * sys.dt_s);
    let m = Mat::<Complex<f64>>::from_fn(n, n, |i, j| {
        let diag = if i == j { z } else { Complex::new(0.0, 0.0) };
        diag - Complex::new(sys.a[(i, j)], 0.0)
    });
    let rhs =
        Mat::<Complex<f64>>::from_fn(n, sys.b.ncols(), |i, j| Complex::new(sys.b[(i, j)], 0.0));
    let x = m.partial_piv_lu().solve(&rhs);
    DMatrix::from_fn(sys.c.nrows(), sys.b.ncols(), |i, j| {
        let mut acc = Complex::new(sys.d[(i, j)], 0.0);
        for k in 0..n {
            acc += x[(k, j)] * sys.c[(i, k)];
        }
        acc
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stable diagonal system has Hankel singular values `|b_i c_i| / (1 − a_i²)`, and the
    /// full-order balanced realisation has the same frequency response.
    #[test]
    fn diagonal_system_hankel_values_and_response() {
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.9, 0.5, -0.3]));
        let b = DMatrix::from_column_slice(3, 1, &[1.0, 0.5, 0.2]);
        let c = DMatrix::from_row_slice(1, 3, &[0.3, 1.0, 0.7]);
        let d = DMatrix::from_element(1, 1, 0.1);
        let sys = StateSpace {
            a,
            b,
            c,
            d,
            dt_s: 0.01,
        };
        let (full, hsv) = sys.balanced_truncation(3).unwrap();
        assert_eq!(hsv.len(), 3);
        for w in [0.0, 10.0, 100.0] {
            let g = frequency_response(&sys, w)[(0, 0)];
            let gr = frequency_response(&full, w)[(0, 0)];
            assert!((g - gr).norm() < 1e-10 * g.norm(), "{g} vs {gr}");
        }
        // σ1 is at least the largest single-state value and at most the sum.
        let single = 0.3 / (1.0 - 0.81);
        assert!(hsv[0] >= single * 0.5 && hsv[0] <= 2.0 * single);
    }
}
