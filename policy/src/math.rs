//! The densities and weights an actor computes while it acts, on plain slices: the
//! reference the learner's tensor versions are tested against.

/// ln(2π) / 2.
pub const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// Log-density of `action` under a diagonal Gaussian with mean `mean` and state-independent
/// log standard deviation `log_std`: `Σ_i −½((a_i−μ_i)/σ_i)² − log σ_i − ½ln 2π`.
///
/// # Shapes
/// `action`, `mean`, `log_std`: `[act_dim]`.
pub fn gaussian_log_prob(action: &[f32], mean: &[f32], log_std: &[f32]) -> f64 {
    action
        .iter()
        .zip(mean)
        .zip(log_std)
        .map(|((&a, &m), &ls)| {
            let z = (f64::from(a) - f64::from(m)) / f64::from(ls).exp();
            -0.5 * z * z - f64::from(ls) - HALF_LN_2PI
        })
        .sum()
}

/// ln(1 − tanh²u) = 2 (ln 2 − u − softplus(−2u)): the log-Jacobian of a = tanh(u), exact
/// where 1 − tanh²u rounds to 0 (|u| > 9 in f32).
pub fn log_one_minus_tanh_sq(u: f64) -> f64 {
    let y = -2.0 * u;
    let softplus = y.max(0.0) + (-y.abs()).exp().ln_1p();
    2.0 * (std::f64::consts::LN_2 - u - softplus)
}

/// Log-density of a tanh-squashed Gaussian's sample a = tanh(u), u ~ N(μ, σ²) (SAC's
/// actor, Haarnoja et al. 2018 appendix C): `log N(u; μ, σ) − Σ_i ln(1 − tanh²u_i)`,
/// given the pre-squash `u`.
///
/// # Shapes
/// `u`, `mean`, `log_std`: `[act_dim]`.
pub fn squashed_log_prob(u: &[f32], mean: &[f32], log_std: &[f32]) -> f64 {
    gaussian_log_prob(u, mean, log_std) - u.iter().map(|&u| log_one_minus_tanh_sq(f64::from(u))).sum::<f64>()
}

/// Entropy of a diagonal Gaussian: `Σ_i ½ + ½ln 2π + log σ_i`.
pub fn gaussian_entropy(log_std: &[f32]) -> f64 {
    log_std.iter().map(|&ls| 0.5 + HALF_LN_2PI + f64::from(ls)).sum()
}

/// KL(N(μ₁, σ₁²) ‖ N(μ₂, σ₂²)) of two diagonal Gaussians.
pub fn gaussian_kl(mean1: &[f32], log_std1: &[f32], mean2: &[f32], log_std2: &[f32]) -> f64 {
    (0..mean1.len())
        .map(|i| {
            let (m1, s1, m2, s2) = (f64::from(mean1[i]), f64::from(log_std1[i]), f64::from(mean2[i]), f64::from(log_std2[i]));
            s2 - s1 + ((2.0 * s1).exp() + (m1 - m2).powi(2)) / (2.0 * (2.0 * s2).exp()) - 0.5
        })
        .sum()
}

/// DSR's weight of the action increment (DSR eq. 35): `S(e) = α_max / (1 + exp(−k (e − c)))`.
/// With `k < 0` a small RND error (a state–skill pair refined often) gives α → α_max and a
/// large one (novel) gives α → 0. Computed without overflow for any finite input.
pub fn rnd_weight(error: f64, alpha_max: f64, k: f64, c: f64) -> f64 {
    let x = -k * (error - c);
    // 1 / (1 + e^x), stable on both sides.
    if x > 0.0 {
        let e = (-x).exp();
        alpha_max * e / (1.0 + e)
    } else {
        alpha_max / (1.0 + x.exp())
    }
}

/// ReSkill's scheduled residual weight of the global env step: `w = 1 / (1 + exp(−k_s (step − C)))`.
pub fn reskill_weight(step: f64, k_s: f64, c: f64) -> f64 {
    rnd_weight(step, 1.0, k_s, c)
}

/// The rows `rows` of a row-major table of `width` columns, in that order (a minibatch's
/// rows of an epoch's batch): `out[k·width + j] = source[rows[k]·width + j]`.
pub fn gather_rows(source: &[f32], width: usize, rows: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * width);
    for &row in rows {
        out.extend_from_slice(&source[row * width..(row + 1) * width]);
    }
    out
}

/// tanh of every value in place, by Eigen's rational approximation (`generic_fast_tanh_float`,
/// a degree 13/6 minimax fit), evaluated in f64 — where it stays within 3e-8 of tanh up to
/// |x| = 9, beyond which tanh rounds to ±1 in f32 — and rounded once: within 1e-7 of tanh
/// everywhere. A plain loop of
/// multiplies and one divide that the compiler vectorises, where libm's scalar `tanhf`
/// costs ≈ 13 ns an element here. NaN stays NaN.
pub fn tanh_in_place(values: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F (checked just above); the same code and bits, as below.
        unsafe { tanh_avx512(values) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above). The loop is the same code, and
        // Rust neither contracts nor reassociates float operations, so both paths return
        // the same bits.
        unsafe { tanh_avx2(values) };
        return;
    }
    tanh_loop(values);
}

/// [`tanh_loop`] compiled for AVX2 (four f64 lanes instead of SSE2's two).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tanh_avx2(values: &mut [f32]) {
    tanh_loop(values);
}

/// [`tanh_loop`] compiled for AVX-512 (eight f64 lanes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn tanh_avx512(values: &mut [f32]) {
    tanh_loop(values);
}

#[inline(always)]
fn tanh_loop(values: &mut [f32]) {
    const CLAMP: f64 = 9.0;
    const A: [f64; 7] = [
        4.893_524_558_917_86e-3,
        6.372_619_288_754_36e-4,
        1.485_722_357_179_79e-5,
        5.122_297_090_371_14e-8,
        -8.604_671_522_137_35e-11,
        2.000_187_904_824_77e-13,
        -2.760_768_477_423_55e-16,
    ];
    const B: [f64; 4] = [4.893_525_185_543_85e-3, 2.268_434_632_439e-3, 1.185_347_056_866_54e-4, 1.198_258_394_667_02e-6];
    for v in values.iter_mut() {
        let x = f64::from(*v).clamp(-CLAMP, CLAMP);
        let x2 = x * x;
        let p = x * (A[0] + x2 * (A[1] + x2 * (A[2] + x2 * (A[3] + x2 * (A[4] + x2 * (A[5] + x2 * A[6]))))));
        let q = B[0] + x2 * (B[1] + x2 * (B[2] + x2 * B[3]));
        *v = (p / q) as f32;
    }
}

/// `[rows, a]` and `[rows, b]` row-major → `[rows, a + b]`.
pub fn concat_rows(parts: &[(&[f32], usize)], rows: usize) -> Vec<f32> {
    let width: usize = parts.iter().map(|(_, w)| w).sum();
    let mut out = Vec::with_capacity(rows * width);
    for r in 0..rows {
        for (data, w) in parts {
            out.extend_from_slice(&data[r * w..(r + 1) * w]);
        }
    }
    out
}

/// Log-softmax of each row of `logits` `[rows, n]`, in f64 (max-shifted).
pub fn log_softmax_rows(logits: &[f32], n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(logits.len());
    for row in logits.chunks_exact(n) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
        let log_sum = row.iter().map(|&v| (f64::from(v) - max).exp()).sum::<f64>().ln() + max;
        out.extend(row.iter().map(|&v| f64::from(v) - log_sum));
    }
    out
}

/// The category of a uniform draw `u` ∈ [0, 1) under log-probabilities `log_probs`
/// (inverse CDF; the last category takes any rounding remainder).
pub fn sample_categorical(log_probs: &[f64], u: f64) -> usize {
    let mut cumulative = 0.0;
    for (i, lp) in log_probs.iter().enumerate() {
        cumulative += lp.exp();
        if u < cumulative {
            return i;
        }
    }
    log_probs.len() - 1
}

#[cfg(test)]
mod tests {
    #[test]
    fn gathered_rows_are_the_source_rows_in_the_given_order() {
        let source: Vec<f32> = (0..12).map(|v| v as f32).collect(); // 4 rows of 3
        let rows = [2, 0, 2, 3];
        let gathered = gather_rows(&source, 3, &rows);
        let source_ref = &source;
        let plain: Vec<f32> = rows.iter().flat_map(|&r| (0..3).map(move |j| source_ref[r * 3 + j])).collect();
        assert_eq!(gathered, plain);
        assert_eq!(gathered, [6.0, 7.0, 8.0, 0.0, 1.0, 2.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
        assert!(gather_rows(&source, 3, &[]).is_empty());
    }

    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn gaussian_formulas_by_hand() {
        // Standard normal at 0: −½ ln 2π per dimension.
        assert!(close(gaussian_log_prob(&[0.0, 0.0], &[0.0, 0.0], &[0.0, 0.0]), -2.0 * HALF_LN_2PI, 1e-12));
        // σ = e, a − μ = e: −½ − 1 − ½ ln 2π.
        let e = std::f32::consts::E;
        assert!(close(gaussian_log_prob(&[e], &[0.0], &[1.0]), -1.5 - HALF_LN_2PI, 1e-6));
        assert!(close(gaussian_entropy(&[0.0]), 0.5 + HALF_LN_2PI, 1e-12));
        assert!(close(gaussian_kl(&[0.3], &[0.2], &[0.3], &[0.2]), 0.0, 1e-12));
        // KL(N(1,1) ‖ N(0,1)) = ½.
        assert!(close(gaussian_kl(&[1.0], &[0.0], &[0.0], &[0.0]), 0.5, 1e-12));
    }

    #[test]
    fn rnd_weight_by_hand_and_against_the_plain_formula() {
        // At e = c the weight is α_max / 2.
        assert!(close(rnd_weight(0.025, 1.0, -300.0, 0.025), 0.5, 1e-12));
        assert!(close(rnd_weight(0.01, 0.6, -10.0, 0.01), 0.3, 1e-12));
        // k < 0: small errors → α_max, large → 0.
        assert!(rnd_weight(0.0, 1.0, -300.0, 0.025) > 0.999);
        assert!(rnd_weight(0.1, 1.0, -300.0, 0.025) < 1e-9);
        for &(e, a, k, c) in
            &[(0.03f64, 1.0f64, -300.0f64, 0.025f64), (0.5, 0.6, -10.0, 0.01), (1e6, 1.0, -20.0, 0.04), (-1e6, 1.0, -20.0, 0.04)]
        {
            let plain = a / (1.0 + (-k * (e - c)).exp());
            let stable = rnd_weight(e, a, k, c);
            assert!(stable.is_finite() && close(stable, plain, 1e-12), "{e}: {stable} vs {plain}");
        }
        // ReSkill: 1/2 at C, → 1 long after it.
        assert!(close(reskill_weight(18_000.0, 0.001, 18_000.0), 0.5, 1e-12));
        assert!(close(reskill_weight(0.0, 0.001, 18_000.0), 1.0 / (1.0 + 18f64.exp()), 1e-9));
        assert!(reskill_weight(1e6, 0.001, 18_000.0) > 0.999);
    }

    #[test]
    fn fast_tanh_matches_the_reference() {
        let mut xs: Vec<f32> = (-200_000..=200_000).map(|i| i as f32 * 5e-5).collect();
        xs.extend([
            -1e-30,
            1e-30,
            0.0,
            -0.0,
            3.9e-4,
            4.1e-4,
            -7.9,
            7.9,
            8.0,
            -8.0,
            20.0,
            -20.0,
            1e30,
            -1e30,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ]);
        let mut values = xs.clone();
        tanh_in_place(&mut values);
        let mut worst = 0.0f64;
        for (&x, &t) in xs.iter().zip(&values) {
            let error = (f64::from(t) - f64::from(x).tanh()).abs();
            worst = worst.max(error);
            assert!(error < 1e-7, "tanh({x}) = {t}, reference {}", f64::from(x).tanh());
            assert!(t.abs() <= 1.0, "tanh({x}) = {t} is outside [-1, 1]");
        }
        assert!(worst > 0.0, "the approximation should differ from tanh somewhere");
        // The portable loop gives the same bits as the dispatched one.
        let mut portable = xs.clone();
        tanh_loop(&mut portable);
        assert!(portable.iter().zip(&values).all(|(a, b)| a.to_bits() == b.to_bits()));
        // And so does every path this CPU can take.
        #[cfg(target_arch = "x86_64")]
        {
            let paths = [
                ("avx2", std::arch::is_x86_feature_detected!("avx2"), tanh_avx2 as unsafe fn(&mut [f32])),
                ("avx512f", std::arch::is_x86_feature_detected!("avx512f"), tanh_avx512),
            ];
            for (feature, _, path) in paths.into_iter().filter(|&(_, available, _)| available) {
                let mut lanes = xs.clone();
                // SAFETY: the CPU has the feature (filtered just above).
                unsafe { path(&mut lanes) };
                assert!(lanes.iter().zip(&portable).all(|(a, b)| a.to_bits() == b.to_bits()), "{feature}");
            }
        }
        let mut nan = [f32::NAN];
        tanh_in_place(&mut nan);
        assert!(nan[0].is_nan());
    }
}
