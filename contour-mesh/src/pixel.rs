//! The pixel types the meshers read, and the threshold pass over one row of them.

/// Pixels thresholded per step of the generic pass.
const LANES: usize = 16;

/// A pixel value: a primitive number that widens to `f64` exactly (`f64`, `f32`, `u8`,
/// `u16`, `u32`, `i8`, `i16`, `i32`), so that an image is read as it is, not through a
/// copy. Its one method is the threshold pass; `f32` overrides it to compare in `f32`
/// (twice the lanes of `f64`), with the same result.
///
/// ```
/// use contour_mesh::Pixel;
/// let mut ink = [9u8; 4];
/// assert!(f32::ink_row(&[0.2, 0.5, 0.49999997, 1.0], 0.5, &mut ink));
/// assert_eq!(ink, [0, 1, 0, 1]);
/// // Just above 0.5 in f64: no f32 below 0.50000006 reaches it.
/// f32::ink_row(&[0.5, 0.50000006, 0.7, 0.1], 0.5 + 1e-12, &mut ink);
/// assert_eq!(ink, [0, 1, 1, 0]);
/// assert!(u8::ink_row(&[3, 7], 5.0, &mut ink[..2]) && ink[..2] == [0, 1]);
/// assert!(!f64::ink_row(&[f64::NAN, 1.0], 0.5, &mut ink[..2]));
/// ```
pub trait Pixel: Copy + Into<f64> {
    /// Writes into `ink[k]` 1 where `row[k]` is at least `level` (compared in `f64`), else
    /// 0, and returns whether every value of `row` is finite. `ink` is as long as `row`.
    fn ink_row(row: &[Self], level: f64, ink: &mut [u8]) -> bool {
        in_lanes::<Self, LANES>(row, ink, |v| {
            let v: f64 = v.into();
            (v >= level, v.is_finite())
        })
    }
}

/// The threshold pass `N` values at a time: `ink[k]` is whether `test(row[k])` says ink,
/// and the result whether it said finite for every value. One flag byte per lane for NaN
/// or infinity, so that the loop vectorises.
#[inline(always)]
fn in_lanes<T: Copy, const N: usize>(
    row: &[T],
    ink: &mut [u8],
    test: impl Fn(T) -> (bool, bool),
) -> bool {
    let mut bad = [0u8; N];
    let one = |o: &mut u8, v: T, bad: &mut u8| {
        let (is_ink, finite) = test(v);
        *o = u8::from(is_ink);
        *bad |= u8::from(!finite);
    };
    let (mut out, mut inp) = (ink.chunks_exact_mut(N), row.chunks_exact(N));
    for (o, i) in (&mut out).zip(&mut inp) {
        for k in 0..N {
            one(&mut o[k], i[k], &mut bad[k]);
        }
    }
    for (o, &v) in out.into_remainder().iter_mut().zip(inp.remainder()) {
        one(o, v, &mut bad[0]);
    }
    bad == [0; N]
}

impl Pixel for f64 {}
impl Pixel for u8 {}
impl Pixel for u16 {}
impl Pixel for u32 {}
impl Pixel for i8 {}
impl Pixel for i16 {}
impl Pixel for i32 {}

impl Pixel for f32 {
    fn ink_row(row: &[f32], level: f64, ink: &mut [u8]) -> bool {
        // For an f32 `v`, `v as f64 >= level` exactly when `v >= t` with `t` the least f32
        // at or above `level` (NaN stays NaN and compares false either way).
        let mut t = level as f32;
        if (t as f64) < level {
            t = t.next_up();
        }
        in_lanes::<f32, { 2 * LANES }>(row, ink, |v| (v >= t, v.is_finite()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Values at and beside the level, and the non-finite ones.
    fn value(level: f64) -> impl Strategy<Value = f32> {
        let l = level as f32;
        prop_oneof![
            Just(l),
            Just(l.next_up()),
            Just(l.next_down()),
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            Just(f32::MIN_POSITIVE / 4.0),
            any::<f32>(),
            -2.0f32..2.0,
        ]
    }

    proptest! {
        /// The f32 pass is the f64 comparison, value by value, at any level (one that is an
        /// f32, one between two, one beyond f32's range), rows of any length.
        #[test]
        fn the_f32_pass_is_the_f64_comparison(
            (level, row) in prop_oneof![
                Just(0.5f64), Just(0.5 + 1e-12), Just(0.5 - 1e-12), Just(1e300), Just(-1e300),
                Just(0.0), Just(-0.0), -2.0f64..2.0,
            ]
            .prop_flat_map(|l| (Just(l), prop::collection::vec(value(l), 0..80))),
        ) {
            let mut ink = vec![7u8; row.len()];
            let finite = f32::ink_row(&row, level, &mut ink);
            for (k, &v) in row.iter().enumerate() {
                prop_assert_eq!(ink[k], u8::from(v as f64 >= level), "value {} at {}", v, level);
            }
            prop_assert_eq!(finite, row.iter().all(|v| v.is_finite()));
            let wide: Vec<f64> = row.iter().map(|&v| v as f64).collect();
            let mut ink64 = vec![7u8; row.len()];
            prop_assert_eq!(f64::ink_row(&wide, level, &mut ink64), finite);
            prop_assert_eq!(ink64, ink);
        }
    }
}
