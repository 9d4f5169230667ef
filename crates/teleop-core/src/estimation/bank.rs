//! The delay observer's bank of fixed-delay Padé models (`delay_observer.rs`, step 2),
//! stored across the models: entry `i` of every model's state side by side, so that each
//! tick's work is a few loops over the models that the compiler runs in SIMD lanes.
//!
//! Model `j` has the Padé states `w_j` (`n` of them) and the exponential
//! `E_j = exp([[A₁, B₁], [0, 0]]·dt/τ_j)`, whose last row is that of the identity. Per tick
//! the bank scores each model on the echo `y` received now, `e_j = y − (C₁ᵀw_j + D u)` and
//! `J_j ← (1 − β) J_j + β e_j²`, then advances it with the input `u` held,
//! `w_j ← [E_j]_{rows < n} [w_j; u]`. The arithmetic of each model is that of the
//! fixed-size products it replaces (each sum from the first column up, one product at a
//! time), so the results are the same to the bit (a unit test holds them equal); only the
//! layout differs. Nothing here allocates after [`Bank::new`].

use nalgebra::SMatrix;

/// The models' states, exponentials and costs, model index fastest (see the module
/// documentation).
#[derive(Debug, Clone)]
pub(crate) struct Bank {
    /// Models.
    k: usize,
    /// Padé states per model.
    n: usize,
    /// `E_j[i, c]` for rows `i < n` and columns `c ≤ n`, at `(i·(n + 1) + c)·k + j`.
    e: Vec<f64>,
    /// `w_j[i]` at `i·k + j`.
    w: Vec<f64>,
    /// The next states while they are computed, laid out as `w`.
    next: Vec<f64>,
    /// The costs `J_j`.
    cost: Vec<f64>,
}

impl Bank {
    /// A bank of the models whose exponentials are `exps` (`S = n + 1`), all states and
    /// costs zero.
    pub(crate) fn new<const S: usize>(exps: &[SMatrix<f64, S, S>]) -> Self {
        let (k, n) = (exps.len(), S - 1);
        let mut e = vec![0.0; n * S * k];
        for (j, m) in exps.iter().enumerate() {
            for i in 0..n {
                for c in 0..S {
                    e[(i * S + c) * k + j] = m[(i, c)];
                }
            }
        }
        Self {
            k,
            n,
            e,
            w: vec![0.0; n * k],
            next: vec![0.0; n * k],
            cost: vec![0.0; k],
        }
    }

    /// The costs `J_j`, one per model.
    pub(crate) fn costs(&self) -> &[f64] {
        &self.cost
    }

    /// State `i` of model `j`.
    pub(crate) fn state(&self, j: usize, i: usize) -> f64 {
        self.w[i * self.k + j]
    }

    /// Whether every state of model `j` is finite.
    pub(crate) fn finite(&self, j: usize) -> bool {
        (0..self.n).all(|i| self.state(j, i).is_finite())
    }

    /// Set every cost to zero if any is not finite.
    pub(crate) fn clear_non_finite_costs(&mut self) {
        if self.cost.iter().any(|v| !v.is_finite()) {
            self.cost.iter_mut().for_each(|v| *v = 0.0);
        }
    }

    /// Row `i` of the states (`i < n`; a row past the last reads the first, for the
    /// fixed-size arrays of rows below), each of length `k`.
    fn rows<const S: usize>(w: &[f64], k: usize) -> [&[f64]; S] {
        std::array::from_fn(|i| &w[(i % (S - 1)) * k..][..k])
    }

    /// Score every model on the echo `y` with the input `u` (`c1`: `C₁`, `S` entries, the
    /// last 0; `d`: `D`; `beta`: the cost's forgetting factor).
    pub(crate) fn score<const S: usize>(
        &mut self,
        c1: &[f64; S],
        d: f64,
        u: f64,
        y: f64,
        beta: f64,
    ) {
        let k = self.k;
        let w = Self::rows::<S>(&self.w, k);
        let du = d * u;
        for (j, jc) in self.cost[..k].iter_mut().enumerate() {
            let echo = dot_without_last::<S>(|i| c1[i] * w[i][j]);
            let e = y - (echo + du);
            *jc = (1.0 - beta) * *jc + beta * (e * e);
        }
    }

    /// Advance every model one tick with the input `u` held (`S = n + 1`).
    pub(crate) fn advance<const S: usize>(&mut self, u: f64) {
        let (k, n) = (self.k, S - 1);
        let w = Self::rows::<S>(&self.w, k);
        for (i, out) in self.next.chunks_exact_mut(k).enumerate().take(n) {
            let e: [&[f64]; S] = std::array::from_fn(|c| &self.e[(i * S + c) * k..][..k]);
            for (j, o) in out.iter_mut().enumerate() {
                let mut v = e[0][j] * w[0][j];
                for c in 1..n {
                    v += e[c][j] * w[c][j];
                }
                *o = v + e[n][j] * u;
            }
        }
        std::mem::swap(&mut self.w, &mut self.next);
    }
}

/// `Σᵢ p(i)` over `i < S − 1`, summed as nalgebra sums the dot product of two `S`-vectors
/// (a special case for `S ≤ 4`, eight accumulators from 8 on) whose last products are
/// zero: `C₁`'s last entry is 0, and adding a zero changes no sum but for the sign of a
/// zero, which the squared error does not see. For `S ≤ 15` (one pass of the eight
/// accumulators); the delay observer's orders go to 10 (`S = 11`).
#[inline(always)]
fn dot_without_last<const S: usize>(p: impl Fn(usize) -> f64) -> f64 {
    let n = S - 1;
    match S {
        4 => (p(0) + p(2)) + p(1),
        8.. => {
            let mut res = 0.0;
            for i in 0..4 {
                res += if i + 4 < n { p(i) + p(i + 4) } else { p(i) };
            }
            for i in 8..n {
                res += p(i);
            }
            res
        }
        _ => {
            let mut res = 0.0;
            for i in 0..n {
                res += p(i);
            }
            res
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SVector;

    /// The bank of `S − 1` Padé states against the fixed-size products it replaces, bit
    /// for bit, over ticks of varied inputs (exact zeros among them).
    fn matches_the_fixed_size_products<const S: usize>() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64 ^ S as u64;
        let mut r = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let exps: Vec<SMatrix<f64, S, S>> = (0..7)
            .map(|_| {
                let mut m = SMatrix::<f64, S, S>::from_fn(|_, _| r());
                m.set_row(
                    S - 1,
                    &SMatrix::<f64, 1, S>::from_fn(|_, c| f64::from(c == S - 1)),
                );
                m
            })
            .collect();
        let c1 = SVector::<f64, S>::from_fn(|i, _| if i + 1 < S { 10.0 * r() } else { 0.0 });
        let (d, beta) = (-1.0, 0.05);
        let mut bank = Bank::new(&exps);
        let mut z = vec![SVector::<f64, S>::zeros(); exps.len()];
        let mut cost = vec![0.0; exps.len()];
        for tick in 0..300 {
            let u = if tick % 17 == 0 { 0.0 } else { r() };
            let y = r();
            for (zj, jc) in z.iter().zip(cost.iter_mut()) {
                let e = y - (c1.dot(zj) + d * u);
                *jc = (1.0 - beta) * *jc + beta * (e * e);
            }
            for (zj, e) in z.iter_mut().zip(&exps) {
                zj[S - 1] = u;
                *zj = e * *zj;
            }
            bank.score::<S>(&c1.into(), d, u, y, beta);
            bank.advance::<S>(u);
            for (j, zj) in z.iter().enumerate() {
                assert_eq!(
                    bank.costs()[j].to_bits(),
                    cost[j].to_bits(),
                    "S {S} cost {j}"
                );
                for i in 0..S - 1 {
                    assert_eq!(
                        bank.state(j, i).to_bits(),
                        zj[i].to_bits(),
                        "S {S} w {j} {i}"
                    );
                }
                assert!(bank.finite(j));
            }
        }
    }

    #[test]
    fn is_the_fixed_size_products_to_the_bit_for_every_order() {
        matches_the_fixed_size_products::<2>();
        matches_the_fixed_size_products::<3>();
        matches_the_fixed_size_products::<4>();
        matches_the_fixed_size_products::<5>();
        matches_the_fixed_size_products::<6>();
        matches_the_fixed_size_products::<7>();
        matches_the_fixed_size_products::<8>();
        matches_the_fixed_size_products::<9>();
        matches_the_fixed_size_products::<10>();
        matches_the_fixed_size_products::<11>();
    }
}
