//! Statistics for the studies (Monte Carlo, sweeps, compare, bench;
//! paper III-C, Fig. 13): sample mean, standard deviation, standard error
//! and median, and the paired Wilcoxon signed-rank test that says whether
//! one solver's per-run tracking errors are systematically below another's
//! under common random numbers.
//!
//! Empty input, one rule for all of [`mean`], [`sd`], [`se`] and [`median`]:
//! no values give NaN — there is no such number, and NaN says so in a table
//! (`NaN`), a CSV cell (`NaN`) and JSON (serde_json writes `null`) rather
//! than passing for a measured 0. One value has sd and se 0.
//!
//! Wilcoxon signed-rank, two-sided, for paired samples a_r, b_r:
//! * d_r = a_r − b_r; zero differences are dropped (Wilcoxon's convention),
//!   leaving n′ pairs;
//! * |d_r| are ranked 1..n′, tied magnitudes getting their average rank;
//! * W+ = sum of the ranks of the positive d_r, W− that of the negative ones.
//!
//! p-value:
//! * n′ ≤ [`EXACT_MAX`]: exact, by counting over all 2^n′ sign assignments of
//!   the observed ranks (a dynamic program over the doubled ranks, which are
//!   integers even with ties), p = min(1, 2·min(P(W+ ≤ w), P(W+ ≥ w)));
//! * larger n′: the normal approximation, E[W+] = n′(n′+1)/4,
//!   Var[W+] = n′(n′+1)(2n′+1)/24 − Σ_ties (t³ − t)/48, with a continuity
//!   correction of ½ toward the mean.
//!
//! The normal tail uses libm's erfc.

use serde::{Deserialize, Serialize};

/// Largest n′ for which the exact distribution is used.
pub const EXACT_MAX: usize = 50;

/// Mean of `xs` (NaN when empty).
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample variance (n − 1 in the denominator; 0 for one value, NaN when
/// empty).
fn var(xs: &[f64]) -> f64 {
    match xs.len() {
        0 => f64::NAN,
        1 => 0.0,
        n => {
            let m = mean(xs);
            xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64
        }
    }
}

/// Sample standard deviation (n − 1 in the denominator; 0 for one value,
/// NaN when empty).
pub fn sd(xs: &[f64]) -> f64 {
    var(xs).sqrt()
}

/// Standard error of the mean, √(var/n) (0 for one value, NaN when empty).
/// As √(var/n), not sd/√n: the two can differ in the last bit, and
/// sweep.json has always held the first.
pub fn se(xs: &[f64]) -> f64 {
    (var(xs) / xs.len() as f64).sqrt()
}

/// The result of a paired signed-rank test of `a` against `b`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wilcoxon {
    /// Pairs.
    pub n: usize,
    /// Pairs with a non-zero difference (n′).
    pub n_nonzero: usize,
    /// Rank sum of the pairs with a > b.
    pub w_plus: f64,
    /// Rank sum of the pairs with a < b.
    pub w_minus: f64,
    /// Standardized W+ (normal approximation, continuity-corrected; 0 when
    /// n′ = 0). Negative when a tends to be below b.
    pub z: f64,
    /// Two-sided p-value.
    pub p_value: f64,
    /// Whether `p_value` is exact (else normal approximation).
    pub exact: bool,
    /// Median of the differences a − b (all pairs, zeros included).
    pub median_difference: f64,
}

/// Average ranks (1-based) of `v`, ties sharing the mean of their positions;
/// also Σ (t³ − t) over the tie groups.
fn ranks(v: &[f64]) -> (Vec<f64>, f64) {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
    let mut r = vec![0.0; v.len()];
    let mut ties = 0.0;
    let mut s = 0;
    while s < idx.len() {
        let mut e = s + 1;
        while e < idx.len() && v[idx[e]] == v[idx[s]] {
            e += 1;
        }
        // Positions s..e (0-based) share rank mean(s+1..=e).
        let avg = (s + 1 + e) as f64 / 2.0;
        for &i in &idx[s..e] {
            r[i] = avg;
        }
        let t = (e - s) as f64;
        ties += t * t * t - t;
        s = e;
    }
    (r, ties)
}

/// The paired two-sided Wilcoxon signed-rank test of `a` against `b`
/// (same length). A pair with a NaN (a run without an estimate) is removed
/// first and not counted in `n`.
pub fn wilcoxon_signed_rank(a: &[f64], b: &[f64]) -> Wilcoxon {
    assert_eq!(a.len(), b.len(), "paired samples of different lengths");
    let diffs: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(x, y)| x - y)
        .filter(|d| !d.is_nan())
        .collect();
    let n = diffs.len();
    let nz: Vec<f64> = diffs.iter().copied().filter(|d| *d != 0.0).collect();
    let m = nz.len();
    let median_difference = median(&diffs);
    if m == 0 {
        return Wilcoxon {
            n,
            n_nonzero: 0,
            w_plus: 0.0,
            w_minus: 0.0,
            z: 0.0,
            p_value: 1.0,
            exact: true,
            median_difference,
        };
    }
    let mags: Vec<f64> = nz.iter().map(|d| d.abs()).collect();
    let (r, ties) = ranks(&mags);
    let w_plus: f64 = nz
        .iter()
        .zip(&r)
        .filter(|(d, _)| **d > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total = (m * (m + 1)) as f64 / 2.0;
    let w_minus = total - w_plus;
    let mf = m as f64;
    let mu = mf * (mf + 1.0) / 4.0;
    let var = mf * (mf + 1.0) * (2.0 * mf + 1.0) / 24.0 - ties / 48.0;
    let dev = w_plus - mu;
    // Continuity correction: ½ toward the mean, never past it.
    let z = if var > 0.0 {
        dev.signum() * (dev.abs() - 0.5).max(0.0) / var.sqrt()
    } else {
        0.0
    };
    let (p_value, exact) = if m <= EXACT_MAX {
        (exact_p(&r, w_plus), true)
    } else {
        ((2.0 * normal_upper_tail(z.abs())).min(1.0), false)
    };
    Wilcoxon {
        n,
        n_nonzero: m,
        w_plus,
        w_minus,
        z,
        p_value,
        exact,
        median_difference,
    }
}

/// Exact two-sided p of W+ = `w` given the ranks `r` (possibly averaged):
/// under H0 each rank's sign is a fair coin. Doubled ranks are integers, so
/// the distribution of 2·W+ is a subset-sum count.
fn exact_p(r: &[f64], w: f64) -> f64 {
    let dr: Vec<usize> = r.iter().map(|x| (2.0 * x).round() as usize).collect();
    let max: usize = dr.iter().sum();
    // prob[s] = P(2·W+ = s), built one rank at a time.
    let mut prob = vec![0.0f64; max + 1];
    prob[0] = 1.0;
    let mut reach = 0;
    for &d in &dr {
        for s in (0..=reach).rev() {
            let p = prob[s] * 0.5;
            prob[s] = p;
            prob[s + d] += p;
        }
        reach += d;
    }
    let w2 = (2.0 * w).round() as usize;
    let lower: f64 = prob[..=w2].iter().sum();
    let upper: f64 = prob[w2..].iter().sum();
    (2.0 * lower.min(upper)).min(1.0)
}

/// Standard normal quantiles for the planning estimate below: z at
/// 1 − 0.05/2 (a two-sided test at α = 0.05) and at 0.80 (power 80 %).
const Z_975: f64 = 1.959_963_984_540_054;
const Z_80: f64 = 0.841_621_233_572_914_3;

/// How many paired runs a study needs for 80 % power at α = 0.05
/// (two-sided) if the true mean difference were `mean_diff` with per-run sd
/// `sd_diff`: the normal approximation n = ((z₀.₉₇₅ + z₀.₈₀)·σ/μ)² of the
/// paired t-test, divided by 3/π, the Wilcoxon signed-rank test's asymptotic
/// efficiency relative to it for normal differences (Hodges & Lehmann 1956).
/// A planning number from the observed effect, not a test: `None` when the
/// difference is zero or the inputs are not finite.
/// The fewest pairs with which the exact signed-rank test can reach
/// p < 0.05 (two-sided).
pub const MIN_WILCOXON_PAIRS: u64 = 6;

pub fn paired_runs_for_power(mean_diff: f64, sd_diff: f64) -> Option<u64> {
    if !(mean_diff.is_finite() && sd_diff.is_finite()) || mean_diff == 0.0 {
        return None;
    }
    let k = (Z_975 + Z_80) * sd_diff / mean_diff;
    let n = (k * k / (3.0 / std::f64::consts::PI)).ceil();
    // At least six pairs: the exact two-sided test's smallest p with n
    // pairs is 2/2ⁿ (every difference of one sign), below 0.05 only from
    // n = 6 (2/64 = 0.031; n = 5 gives 2/32 = 0.0625). No absurd counts
    // from a tiny difference either.
    Some(n.clamp(MIN_WILCOXON_PAIRS as f64, u64::MAX as f64) as u64)
}

/// Root mean square of `errs` (`None` when empty).
pub fn rmse(errs: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (sq, n) = errs
        .into_iter()
        .fold((0.0, 0usize), |(s, n), e| (s + e * e, n + 1));
    (n > 0).then(|| (sq / n as f64).sqrt())
}

/// Median (NaN when empty).
pub fn median(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

/// P(Z > z) for a standard normal Z.
pub fn normal_upper_tail(z: f64) -> f64 {
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// The complementary error function (libm's, as musl computes it).
pub fn erfc(x: f64) -> f64 {
    libm::erfc(x)
}

#[cfg(test)]
mod tests {
    #[test]
    fn rmse_by_hand() {
        // √((3² + 4²)/2) = √12.5.
        assert_eq!(super::rmse([3.0, 4.0]), Some(12.5f64.sqrt()));
        assert_eq!(super::rmse([-2.0]), Some(2.0));
        assert_eq!(super::rmse([]), None);
    }

    #[test]
    fn runs_for_power_follows_the_normal_approximation() {
        // Effect size μ/σ = 0.5: ((1.95996 + 0.84162)/0.5)² = 31.40 runs for
        // the paired t-test, / (3/π) = 32.88, so 33 for Wilcoxon.
        assert_eq!(paired_runs_for_power(0.5, 1.0), Some(33));
        // The sign of the difference does not matter; the count scales as
        // (σ/μ)²: μ/σ = 0.05 gives 100 × 32.877 = 3287.7 → 3288.
        assert_eq!(paired_runs_for_power(-0.05, 1.0), Some(3288));
        assert_eq!(paired_runs_for_power(0.0, 1.0), None);
        // A large effect (μ/σ = 10: 0.082 by the approximation) still needs
        // the 6 pairs the exact test needs to reach p < 0.05: with 5, all
        // of one sign, p = 2/2⁵ = 0.0625.
        assert_eq!(paired_runs_for_power(10.0, 1.0), Some(6));
        // And the exact test agrees: five differences of one sign give
        // 2/32, six give 2/64.
        let p = |n: usize| {
            let a: Vec<f64> = (1..=n).map(|i| i as f64).collect();
            wilcoxon_signed_rank(&a, &vec![0.0; n]).p_value
        };
        assert!((p(5) - 0.0625).abs() < 1e-12 && (p(6) - 0.03125).abs() < 1e-12);
        assert_eq!(paired_runs_for_power(f64::NAN, 1.0), None);
    }

    use super::*;

    #[test]
    fn mean_and_sd_by_hand() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, Σ(x − 5)² = 32, sd = √(32/7).
        let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&xs), 5.0);
        assert!((sd(&xs) - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(sd(&[3.0]), 0.0);
        assert!(mean(&[]).is_nan());
    }

    #[test]
    fn standard_error_and_the_empty_rule() {
        // 2, 4, 4, 4, 5, 5, 7, 9: sd = √(32/7) (above), n = 8, so
        // se = √(32/7)/√8 = √(4/7).
        let xs = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert!((se(&xs) - (4.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!((sd(&[3.0]), se(&[3.0])), (0.0, 0.0));
        // No values: NaN from every one of them.
        for f in [mean, sd, se, median] {
            assert!(f(&[]).is_nan());
        }
        // 1, 3, 8, 10: the two middle values' mean, (3 + 8)/2.
        assert_eq!(median(&[10.0, 1.0, 8.0, 3.0]), 5.5);
    }

    #[test]
    fn erfc_matches_reference_values() {
        // Values of erfc to 16 digits (Abramowitz & Stegun table 7.1 and
        // standard tables): erfc(0.5), erfc(1), erfc(2), erfc(3), erfc(4).
        for (x, want) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_1),
            (2.0, 0.004_677_734_981_047_266),
            (3.0, 2.209_049_699_858_544e-5),
            (4.0, 1.541_725_790_028_002e-8),
        ] {
            let got = erfc(x);
            assert!(
                (got - want).abs() <= 1e-13 + 1e-10 * want,
                "erfc({x}) = {got}, want {want}"
            );
        }
        assert!((erfc(-1.0) - (2.0 - 0.157_299_207_050_285_1)).abs() < 1e-13);
        // Φ(1.959964) = 0.975: the two-sided 5 % point.
        assert!((normal_upper_tail(1.959_964) - 0.025).abs() < 1e-7);
    }

    #[test]
    fn signed_rank_textbook_critical_value_n10() {
        // n = 10, no ties, no zeros: the tables give T = 8 as the two-sided
        // 5 % critical value, with P(T ≤ 8) = 25/1024 (subsets of 1..10 with
        // sum ≤ 8: 1+1+1+2+2+3+4+5+6 = 25), so p = 50/1024 = 0.048828125.
        // Differences with magnitudes 1..10, negative on 1 and 7 (T− = 8).
        let d = [-1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -7.0, 8.0, 9.0, 10.0];
        let zero = [0.0; 10];
        let w = wilcoxon_signed_rank(&d, &zero);
        assert_eq!((w.n, w.n_nonzero), (10, 10));
        assert_eq!((w.w_plus, w.w_minus), (47.0, 8.0));
        assert!(w.exact);
        assert!((w.p_value - 50.0 / 1024.0).abs() < 1e-15, "{}", w.p_value);
        // The test is antisymmetric in its arguments.
        let back = wilcoxon_signed_rank(&zero, &d);
        assert_eq!((back.w_plus, back.w_minus), (8.0, 47.0));
        assert_eq!(back.p_value, w.p_value);
        assert!(w.z > 0.0 && back.z < 0.0);
    }

    #[test]
    fn signed_rank_with_ties_and_a_zero_by_hand() {
        // a − b = 1.5, −0.5, 2.0, 3.0, −1.0, 0.0, 4.0, 2.0.
        // The zero is dropped: n′ = 7. Sorted magnitudes 0.5(−) 1.0(−) 1.5
        // 2.0 2.0 3.0 4.0 get ranks 1 2 3 4.5 4.5 6 7, so W+ = 25, W− = 3.
        // Exact: doubled ranks 2 4 6 9 9 12 14; 2·W− ≤ 6 for the subsets
        // {}, {2}, {4}, {6}, {2,4}: P(W− ≤ 3) = 5/128, p = 10/128.
        // Normal: μ = 14, σ² = 7·8·15/24 − (2³ − 2)/48 = 34.875,
        // z = (25 − 14 − ½)/√34.875 = 1.77802, p = 2(1 − Φ(1.778)) ≈ 0.0754.
        let a = [2.5, 0.5, 3.0, 4.0, 0.0, 1.0, 5.0, 3.0];
        let b = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let w = wilcoxon_signed_rank(&a, &b);
        assert_eq!((w.n, w.n_nonzero), (8, 7));
        assert_eq!((w.w_plus, w.w_minus), (25.0, 3.0));
        assert!((w.p_value - 10.0 / 128.0).abs() < 1e-15, "{}", w.p_value);
        assert!((w.z - 10.5 / 34.875f64.sqrt()).abs() < 1e-12, "{}", w.z);
        let p_normal = 2.0 * normal_upper_tail(w.z);
        assert!((p_normal - 0.0754).abs() < 2e-4, "{p_normal}");
        assert_eq!(w.median_difference, 1.75);
    }

    #[test]
    fn large_samples_use_the_normal_approximation() {
        // 60 pairs, differences r·(−1)^r for r = 1..60: W+ = sum of the even
        // ranks = 2 + 4 + … + 60 = 930, W− = 900; μ = 915, σ² = 60·61·121/24
        // = 18452.5; z = (930 − 915 − ½)/√18452.5 = 0.10674, p ≈ 0.915.
        let a: Vec<f64> = (1..=60)
            .map(|r| if r % 2 == 0 { r as f64 } else { -(r as f64) })
            .collect();
        let w = wilcoxon_signed_rank(&a, &vec![0.0; 60]);
        assert!(!w.exact);
        assert_eq!((w.w_plus, w.w_minus), (930.0, 900.0));
        assert!((w.z - 14.5 / 18452.5f64.sqrt()).abs() < 1e-12);
        assert!((w.p_value - 0.915).abs() < 1e-3, "{}", w.p_value);
        // Every pair one way: the smallest p the data can give, ≈ 2Φ(−6.73).
        let all: Vec<f64> = (1..=60).map(|r| r as f64).collect();
        let w = wilcoxon_signed_rank(&all, &vec![0.0; 60]);
        assert!(w.p_value < 1e-10 && w.z > 6.0);
    }

    #[test]
    fn identical_samples_give_p_one() {
        let a = [1.0, 2.0, 3.0];
        let w = wilcoxon_signed_rank(&a, &a);
        assert_eq!((w.n_nonzero, w.p_value), (0, 1.0));
    }
}
