//! The largest singular values of a small matrix, computed the same way on every host.
//!
//! libtorch's SVD goes to MKL's LAPACK, whose code path depends on the host's instruction set
//! (and on `MKL_CBWR`). On one AVX-512 host, forcing MKL's AVX2 path changed the bits of the
//! SVD and of nothing else the networks use, and the demo's labels moved from 0.0628 / 0.1154
//! to 0.1320 / 0.0744 (chair / table; bench/README.md, session 39): the co-segmentation
//! carries a last-bit difference in the loss's rank into other labels. Here the values and
//! the singular vectors are computed in `f64` by plain Rust arithmetic (additions,
//! multiplications, divisions and square roots only, each correctly rounded by IEEE 754, in a
//! fixed order), so they are the same bits wherever they run, and the gradient is put back
//! through libtorch as an exact outer product.
//!
//! ```
//! use coseg_nn::tch::Tensor;
//! // Rows (3, 0) and (0, 4): singular values 4 and 3.
//! let m = Tensor::from_slice(&[3.0f32, 0.0, 0.0, 4.0]).view([2, 2]);
//! let [first, second] = coseg_nn::top_singular_values(&m)?;
//! assert!((first.double_value(&[]) - 4.0).abs() < 1e-6);
//! assert!((second.double_value(&[]) - 3.0).abs() < 1e-6);
//! # Ok::<(), coseg_nn::NnError>(())
//! ```

use tch::{Kind, Tensor};

use crate::NnError;

/// The two largest singular values σ1 ≥ σ2 of `m` (`[R, C]`), as scalar tensors that carry
/// the gradient of `m` (∂σk/∂m = uk vkᵀ, as libtorch's SVD backward gives for the values).
/// A matrix with one row or one column has σ2 = 0, without a gradient. Their values are
/// those of [`top_singular_pairs`] rounded to `f32`, whatever the host's kernels.
///
/// # Errors
/// [`NnError::NonFinite`] when `m` holds a NaN or an infinity (a diverging run); libtorch's
/// errors reading `m`.
pub fn top_singular_values(m: &Tensor) -> Result<[Tensor; 2], NnError> {
    let size = m.size();
    let (rows, cols) = match size[..] {
        [rows, cols] => (rows as usize, cols as usize),
        _ => return Err(NnError::Shape { expected: "[rows, columns]", got: size }),
    };
    let values = Vec::<f32>::try_from(&m.detach().to_kind(Kind::Float).contiguous().view([-1]))?;
    let values: Vec<f64> = values.into_iter().map(f64::from).collect();
    if values.iter().any(|v| !v.is_finite()) {
        return Err(NnError::NonFinite);
    }
    let pairs = top_singular_pairs(&values, rows, cols, 2);
    let options = (Kind::Float, m.device());
    let mut out = pairs.iter().map(|pair| {
        let value = Tensor::from(pair.value as f32).to_device(options.1);
        // The forward value is exactly `value` (x − x is 0 for finite x); the backward of
        // `m · (u vᵀ)` summed is the outer product u vᵀ, which rounds alike everywhere
        // (one product per entry, no sums).
        let left = Tensor::from_slice(&to_f32(&pair.left)).view([rows as i64, 1]);
        let right = Tensor::from_slice(&to_f32(&pair.right)).view([1, cols as i64]);
        let direction = (left * right).to_device(options.1);
        let projected = (m * direction).sum(Kind::Float);
        value + (&projected - projected.detach())
    });
    let first = out.next().unwrap_or_else(|| Tensor::zeros([], options));
    let second = out.next().unwrap_or_else(|| Tensor::zeros([], options));
    Ok([first, second])
}

fn to_f32(values: &[f64]) -> Vec<f32> {
    values.iter().map(|&v| v as f32).collect()
}

/// One singular value with its left (`R`) and right (`C`) unit vectors.
#[derive(Debug, Clone, PartialEq)]
pub struct SingularPair {
    pub value: f64,
    pub left: Vec<f64>,
    pub right: Vec<f64>,
}

/// The `count` largest singular values of the row-major `rows × cols` matrix `m`, largest
/// first, with their vectors: the eigenvalues of the smaller Gram matrix (`m mᵀ` or `mᵀ m`)
/// by cyclic Jacobi rotations, the other side's vector as `mᵀ u / σ` (or `m v / σ`). A value
/// under `1e-12 σ1` (numerically zero) gets a zero vector on that side, hence no gradient.
/// Fewer than `count` come back when the matrix has fewer singular values.
pub fn top_singular_pairs(m: &[f64], rows: usize, cols: usize, count: usize) -> Vec<SingularPair> {
    let at = |r: usize, c: usize| m[r * cols + c];
    // The Gram matrix of the shorter side: n × n, n = min(rows, cols).
    let by_rows = rows <= cols;
    let (n, inner) = if by_rows { (rows, cols) } else { (cols, rows) };
    let entry = |i: usize, k: usize| if by_rows { at(i, k) } else { at(k, i) };
    let mut gram = vec![0.0f64; n * n];
    for i in 0..n {
        for j in i..n {
            let mut sum = 0.0;
            for k in 0..inner {
                sum += entry(i, k) * entry(j, k);
            }
            gram[i * n + j] = sum;
            gram[j * n + i] = sum;
        }
    }
    let (eigenvalues, eigenvectors) = symmetric_eigen(gram, n);
    let mut order: Vec<usize> = (0..n).collect();
    // Largest first; equal values keep their index order, so the choice is fixed.
    order.sort_by(|&a, &b| eigenvalues[b].total_cmp(&eigenvalues[a]).then(a.cmp(&b)));
    let largest = order.first().map_or(0.0, |&i| eigenvalues[i].max(0.0).sqrt());
    order
        .into_iter()
        .take(count)
        .map(|index| {
            let value = eigenvalues[index].max(0.0).sqrt();
            let vector: Vec<f64> = (0..n).map(|row| eigenvectors[row * n + index]).collect();
            let other: Vec<f64> = if value > 1e-12 * largest && value > 0.0 {
                (0..inner).map(|k| (0..n).map(|i| entry(i, k) * vector[i]).sum::<f64>() / value).collect()
            } else {
                vec![0.0; inner]
            };
            let (left, right) = if by_rows { (vector, other) } else { (other, vector) };
            SingularPair { value, left, right }
        })
        .collect()
}

/// Eigenvalues and eigenvectors (columns of the row-major `n × n` result) of the symmetric
/// row-major matrix `a`, by cyclic Jacobi rotations until every off-diagonal entry is
/// negligible beside its diagonal ones (at most 64 sweeps; a handful suffice).
fn symmetric_eigen(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..64 {
        let mut rotated = false;
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                let (app, aqq) = (a[p * n + p], a[q * n + q]);
                if apq == 0.0 || apq.abs() <= 1e-18 * (app.abs() + aqq.abs()) {
                    continue;
                }
                rotated = true;
                // The rotation that zeroes a[p][q] (Golub and Van Loan, §8.5), square roots
                // only: no libm function whose last bit could differ between hosts.
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wave(rows: i64, cols: i64, step: f64) -> Tensor {
        (Tensor::arange(rows * cols, (Kind::Float, tch::Device::Cpu)) * step).sin().view([rows, cols])
    }

    #[test]
    fn the_values_and_their_gradients_are_libtorchs_svd() {
        for (rows, cols) in [(8, 134), (16, 134), (40, 12), (1, 5)] {
            let m = (wave(rows, cols, 0.37) + wave(rows, cols, 0.011).square()).set_requires_grad(true);
            let [first, second] = top_singular_values(&m).unwrap();
            (&first + &second * 2.0).backward();
            let ours = m.grad().copy();
            let _ = m.grad().zero_();
            let (_, s, _) = m.svd(true, true);
            let s1 = s.get(0);
            let s2 = if s.size()[0] > 1 { s.get(1) } else { s1.zeros_like() };
            assert!((first.double_value(&[]) - s1.double_value(&[])).abs() < 1e-4 * s1.double_value(&[]));
            assert!((second.double_value(&[]) - s2.double_value(&[])).abs() < 1e-4 * s1.double_value(&[]) + 1e-6);
            (&s1 + &s2 * 2.0).backward();
            let difference = (&ours - m.grad()).abs().max().double_value(&[]);
            assert!(difference < 1e-3, "{rows} × {cols}: gradients differ by {difference}");
        }
    }

    #[test]
    fn the_value_is_the_f64_computation_to_the_bit_and_the_gradient_its_vectors() {
        let m = wave(12, 70, 0.29).set_requires_grad(true);
        let [first, _] = top_singular_values(&m).unwrap();
        first.backward();
        let values = Vec::<f32>::try_from(m.detach().view([-1])).unwrap();
        let pairs = top_singular_pairs(&values.into_iter().map(f64::from).collect::<Vec<_>>(), 12, 70, 1);
        assert_eq!(first.double_value(&[]), f64::from(pairs[0].value as f32));
        let outer: Vec<f32> =
            pairs[0].left.iter().flat_map(|&u| pairs[0].right.iter().map(move |&v| u as f32 * v as f32)).collect();
        assert_eq!(Vec::<f32>::try_from(m.grad().view([-1])).unwrap(), outer);
    }

    #[test]
    fn jacobi_finds_a_known_spectrum() {
        // Rows (3, 0, 0), (0, 0, 2): σ1 = 3 with u = e1, v = e1; σ2 = 2 with u = e2, v = e3.
        let pairs = top_singular_pairs(&[3.0, 0.0, 0.0, 0.0, 0.0, 2.0], 2, 3, 3);
        assert_eq!(pairs.len(), 2, "a 2 × 3 matrix has two singular values");
        assert_eq!(pairs[0].value, 3.0);
        assert_eq!(pairs[1].value, 2.0);
        assert_eq!(pairs[1].right.iter().map(|v| v.abs()).collect::<Vec<_>>(), vec![0.0, 0.0, 1.0]);
        // A rank-one matrix: the second value is zero and carries no vector.
        let pairs = top_singular_pairs(&[1.0, 2.0, 2.0, 4.0], 2, 2, 2);
        assert!((pairs[0].value - 5.0).abs() < 1e-12);
        assert!(pairs[1].value < 1e-7);
    }

    #[test]
    fn a_non_finite_matrix_is_an_error() {
        let m = Tensor::from_slice(&[1.0f32, f32::NAN, 0.0, 1.0]).view([2, 2]);
        assert!(matches!(top_singular_values(&m), Err(NnError::NonFinite)));
    }
}
