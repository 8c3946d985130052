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

#[cfg(test)]
mod tests {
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
}
