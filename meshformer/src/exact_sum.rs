//! Order-independent sums of gradient shards: the reason a run gives the same parameters
//! whatever its layout of processes and threads.
//!
//! Float addition is not associative, so a sum of shard gradients depends on how the shards
//! were grouped (per thread, per process, by MPI's reduction algorithm). Here each tensor
//! (segment) `k` of the flat buffer gets one power of two `2^e_k` chosen from its largest
//! magnitude `M_k` over **all** shards, every value is rounded to the integer
//! `round(g · 2^e_k)`, and the integers are added. Integer addition is associative and
//! exact, so every grouping and order gives the same bits; the total goes back to f32 as
//! `Σ · 2^-e_k`.
//!
//! **Scale.** With `S` shards and `M_k < 2^m`, `e_k = 62 − m − ⌈log₂ S⌉`, so every rounded
//! value is below `2^62 / S` and the sum of `S` of them stays inside `i64`.
//!
//! **Error.** Each rounding moves a value by at most `2^-(e_k+1)`, so the total is off by at
//! most `S · 2^-(e_k+1) ≤ 2^(2⌈log₂ S⌉ − 61) · M_k` before its final rounding to f32: for
//! S = 4, 2^-57 of the tensor's largest entry, far below the 2^-24 relative rounding of the
//! f32 sum it replaces. Only entries under about 2^-33 · M_k lose bits they would have kept.

use std::ops::Range;

/// Raises `max[k]` to the largest `|g|` in segment `k`; a non-finite entry makes it
/// `+∞` (`f64::max` would skip a NaN).
pub fn segment_max(g: &[f32], segments: &[Range<usize>], max: &mut [f64]) {
    for (r, m) in segments.iter().zip(max.iter_mut()) {
        for &x in &g[r.clone()] {
            if !x.is_finite() {
                *m = f64::INFINITY;
            } else {
                *m = m.max(x.abs() as f64);
            }
        }
    }
}

/// The exponent `e` of a segment whose largest magnitude over all `shards` is `max`
/// (finite, ≥ 0): `max · 2^e · shards < 2^62`.
pub fn exponent(max: f64, shards: usize) -> i32 {
    if max == 0.0 {
        return 0;
    }
    // max = f · 2^m with f in [0.5, 1): the biased exponent field gives m exactly.
    let m = ((max.to_bits() >> 52) & 0x7ff) as i32 - 1022;
    let s = (usize::BITS - shards.max(1).saturating_sub(1).leading_zeros()) as i32;
    62 - m - s
}

/// `2^e` exactly, for the range of exponents f32 gradients need.
fn pow2(e: i32) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// Adds `round(g · 2^e_k)` into `acc`, segment by segment.
pub fn accumulate(acc: &mut [i64], g: &[f32], segments: &[Range<usize>], exps: &[i32]) {
    for (r, &e) in segments.iter().zip(exps) {
        let scale = pow2(e);
        for (a, &x) in acc[r.clone()].iter_mut().zip(&g[r.clone()]) {
            *a += (x as f64 * scale).round() as i64;
        }
    }
}

/// The f32 values `acc · 2^-e_k`.
pub fn finish(acc: &[i64], segments: &[Range<usize>], exps: &[i32], out: &mut [f32]) {
    for (r, &e) in segments.iter().zip(exps) {
        let scale = pow2(-e);
        for (o, &a) in out[r.clone()].iter_mut().zip(&acc[r.clone()]) {
            *o = (a as f64 * scale) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn total(shards: &[Vec<f32>], order: &[usize], segments: &[Range<usize>]) -> Vec<f32> {
        let n = shards[0].len();
        let mut max = vec![0.0; segments.len()];
        for s in shards {
            segment_max(s, segments, &mut max);
        }
        let exps: Vec<i32> = max.iter().map(|&m| exponent(m, shards.len())).collect();
        // Two partial accumulators, then their sum: a grouping as two processes make it.
        let (mut a, mut b) = (vec![0i64; n], vec![0i64; n]);
        for (i, &s) in order.iter().enumerate() {
            let acc = if i % 2 == 0 { &mut a } else { &mut b };
            accumulate(acc, &shards[s], segments, &exps);
        }
        for (x, y) in a.iter_mut().zip(&b) {
            *x += y;
        }
        let mut out = vec![0.0; n];
        finish(&a, segments, &exps, &mut out);
        out
    }

    fn shards_strategy() -> impl Strategy<Value = Vec<Vec<f32>>> {
        // Magnitudes from 1e-30 to 1e30 within one tensor, and signs that cancel.
        let value = (-30i32..30, -1.0f32..1.0).prop_map(|(p, m)| m * 10f32.powi(p));
        (1usize..9, 1usize..12).prop_flat_map(move |(s, n)| {
            proptest::collection::vec(proptest::collection::vec(value.clone(), n), s)
        })
    }

    proptest! {
        /// Any order and grouping gives the same bits, and the sum is within the stated bound
        /// of the exact (f64-accumulated) one.
        #[test]
        fn order_free_and_accurate(shards in shards_strategy(), seed in any::<u64>()) {
            let n = shards[0].len();
            let segments = vec![0..n / 2, n / 2..n];
            let forward: Vec<usize> = (0..shards.len()).collect();
            let mut shuffled = forward.clone();
            // A seeded permutation.
            let mut x = seed | 1;
            for i in (1..shuffled.len()).rev() {
                x ^= x << 13; x ^= x >> 7; x ^= x << 17;
                shuffled.swap(i, (x % (i as u64 + 1)) as usize);
            }
            let a = total(&shards, &forward, &segments);
            let b = total(&shards, &shuffled, &segments);
            prop_assert_eq!(
                a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            for r in &segments {
                let m = shards.iter().flat_map(|s| s[r.clone()].iter()).fold(0f64, |m, &v| m.max(v.abs() as f64));
                for j in r.clone() {
                    let exact: f64 = shards.iter().map(|s| s[j] as f64).sum();
                    // Fixed-point error, then the final f32 rounding.
                    let bound = m * 2f64.powi(-50) + exact.abs() * 2f64.powi(-23) + f32::from_bits(1) as f64;
                    prop_assert!((a[j] as f64 - exact).abs() <= bound,
                        "entry {j}: {} vs {exact} (bound {bound})", a[j]);
                }
            }
        }
    }

    #[test]
    fn exponent_keeps_the_sum_in_range() {
        for shards in [1usize, 2, 3, 4, 5, 8, 1000] {
            for max in [
                f32::MIN_POSITIVE as f64 / 1e3,
                1e-30,
                0.75,
                1.0,
                3.0,
                f32::MAX as f64,
            ] {
                let e = exponent(max, shards);
                let worst = max * pow2(e) * shards as f64;
                assert!(worst < 2f64.powi(62), "{shards} shards, max {max}: {worst}");
                // And not wastefully small: one more bit would overflow the bound.
                assert!(
                    worst * 2.0 * shards.next_power_of_two() as f64 / shards as f64
                        >= 2f64.powi(62)
                );
            }
        }
        assert_eq!(exponent(0.0, 4), 0);
    }

    #[test]
    fn non_finite_entries_mark_their_segment() {
        let mut max = vec![0.0; 2];
        segment_max(&[1.0, f32::NAN, -2.0, 0.5], &[0..2, 2..4], &mut max);
        assert_eq!(max, vec![f64::INFINITY, 2.0]);
    }
}
