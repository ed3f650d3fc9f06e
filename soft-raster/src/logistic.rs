//! The logistic function, scalar and over [`LANES`] values at once.
//!
//! The lane version is the rasterizer's `sigmoid(−D/σ)`: its exponential is a polynomial
//! (no library call), so a whole group of pixels stays in vector registers. It agrees with
//! [`sigmoid`] to a few units in the last place; backward never mixes the two (it reads the
//! coverage forward stored), so gradients stay exact for the function that was computed.

use crate::distance::LANES;

/// Numerically stable logistic function: one `exp` of `−|x|` (never overflows), one division.
///
/// ```
/// use soft_raster::sigmoid;
/// assert_eq!(sigmoid(0.0), 0.5);
/// assert!((sigmoid(2.0) + sigmoid(-2.0) - 1.0).abs() < 1e-15);
/// assert_eq!(sigmoid(-800.0), 0.0); // no NaN, no overflow
/// ```
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    let e = (-x.abs()).exp();
    let s = 1.0 / (1.0 + e);
    if x >= 0.0 { s } else { e * s }
}

/// [`sigmoid`] of each lane, with the exponential of [`exp_nonpositive`].
#[inline(always)]
pub(crate) fn sigmoid_lanes(z: &[f64; LANES]) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    for l in 0..LANES {
        let e = exp_nonpositive(-z[l].abs());
        let s = 1.0 / (1.0 + e);
        out[l] = if z[l] >= 0.0 { s } else { e * s };
    }
    out
}

/// `exp(x)` for `x ≤ 0`, as `2^n · e^r` with `n = round(x / ln 2)`, `|r| ≤ ln 2 / 2`, and
/// `e^r` from its Taylor polynomial of degree 13 (truncation error below 5e-18 relative;
/// the result is within a few ulp of the correctly rounded one). Below `x = −708`, where the
/// result would be subnormal, it returns 0 (the logistic function is then below 4e-308).
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    // 1.5·2^52: adding it rounds to an integer, which then sits in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // ln 2 = LN2_HI + LN2_LO with LN2_HI's low 21 mantissa bits zero, so n·LN2_HI is exact
    // for |n| < 2^21 (fdlibm's split).
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let xc = if x >= -708.0 { x } else { -708.0 };
    let shifted = xc * std::f64::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // Σ r^k / k!, k = 0..=13, in Estrin's scheme (pairs, then pairs of pairs): four
    // multiply–adds deep instead of Horner's thirteen, so consecutive lanes' chains overlap.
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let p01 = 1.0 + r;
    let p23 = 0.5 + r * (1.0 / 6.0);
    let p45 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let p67 = 1.0 / 720.0 + r * (1.0 / 5_040.0);
    let p89 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let p1011 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let p1213 = 1.0 / 479_001_600.0 + r * (1.0 / 6_227_020_800.0);
    let q0 = p01 + r2 * p23;
    let q1 = p45 + r2 * p67;
    let q2 = p89 + r2 * p1011;
    let p = (q0 + r4 * q1) + r8 * (q2 + r4 * p1213);
    // 2^n from the integer in the low bits of `shifted` (n ≥ −1022 here: a normal number).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f64::from_bits(n_bits.wrapping_add(1023) << 52);
    // 0 below the range through a bit mask, not a select: a select here lets the compiler
    // branch around the whole polynomial per lane, which stops it vectorising.
    let in_range = u64::from(x >= -708.0).wrapping_neg();
    f64::from_bits((p * scale).to_bits() & in_range)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_exp_is_within_a_few_ulp() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = -708.0 * (i as f64 / 200_000.0).powi(3);
            let (a, b) = (exp_nonpositive(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-709.0), 0.0);
        assert_eq!(exp_nonpositive(f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn lanes_agree_with_the_scalar_logistic() {
        let z: [f64; LANES] = [-800.0, -30.0, -1.5, -1e-9, 0.0, 2e-3, 7.0, 40.0];
        let s = sigmoid_lanes(&z);
        for l in 0..LANES {
            let r = sigmoid(z[l]);
            assert!(
                (s[l] - r).abs() <= 4.0 * f64::EPSILON * r,
                "{}: {} vs {r}",
                z[l],
                s[l]
            );
        }
    }
}
