//! Soft IoU loss (paper eq. 9, SoftRas' `iou_loss`) and bilinear resampling of targets.
//!
//! Per image `IoU = Σ P·T / (Σ (P + T − P·T) + 1e-6)`; the loss over a batch of `B` images is
//! `1 − (1/B) Σ_b IoU_b` (the mean of per-image IoUs, not a pooled IoU). With `U` the
//! smoothed union and `X` the intersection,
//! `∂IoU/∂P_i = (T_i·U − X·(1 − T_i)) / U²`.
//!
//! The weighted form gives pixel `i` the weight `W_i ≥ 0` in both sums,
//! `IoU_W = Σ W·P·T / (Σ W·(P + T − P·T) + 1e-6)`, and its gradient is the same formula
//! times `W_i`; all weights 1 is the plain IoU bit for bit.

use crate::error::RasterError;

/// The smoothing term added to the union.
///
/// ```
/// use soft_raster::{IOU_EPS, soft_iou};
/// // Two empty images: 0/ε, not NaN.
/// assert_eq!(soft_iou(&[0.0; 4], &[0.0; 4])?, 0.0);
/// assert!(IOU_EPS > 0.0 && IOU_EPS < 1e-3);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub const IOU_EPS: f64 = 1e-6;

/// Soft IoU of a prediction and a target of the same size.
///
/// ```
/// use soft_raster::soft_iou;
/// // Σ min-free form: Σpt / (Σp + Σt − Σpt + ε).
/// let iou = soft_iou(&[1.0, 0.5, 0.0], &[1.0, 1.0, 0.0])?;
/// assert!((iou - 1.5 / 2.0).abs() < 1e-5);
/// assert!(soft_iou(&[1.0], &[1.0, 0.0]).is_err());
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn soft_iou(pred: &[f64], target: &[f64]) -> Result<f64, RasterError> {
    check(pred, target)?;
    let (x, u) = inter_union(pred, target, ones());
    Ok(x / u)
}

/// Soft IoU with a weight per pixel (see the module docs): a pixel of weight `w` counts as
/// `w` pixels in the intersection and the union.
///
/// ```
/// use soft_raster::{soft_iou, soft_iou_weighted};
/// let (p, t) = ([1.0, 0.5, 1.0], [1.0, 1.0, 0.0]);
/// // Covering the third pixel, paper, costs three times as much with weight 3.
/// let iou = soft_iou_weighted(&p, &t, &[1.0, 1.0, 3.0])?;
/// assert!((iou - 1.5 / 5.0).abs() < 1e-6);
/// assert_eq!(soft_iou_weighted(&p, &t, &[1.0; 3])?, soft_iou(&p, &t)?);
/// assert!(soft_iou_weighted(&p, &t, &[1.0, -1.0, 1.0]).is_err());
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn soft_iou_weighted(pred: &[f64], target: &[f64], weight: &[f64]) -> Result<f64, RasterError> {
    check(pred, target)?;
    check_weights(pred, weight)?;
    let (x, u) = inter_union(pred, target, weight.iter().copied());
    Ok(x / u)
}

/// Weight 1 for every pixel: `1·v` is `v` exactly, so the weighted arithmetic with these
/// is the plain one.
fn ones() -> std::iter::Repeat<f64> {
    std::iter::repeat(1.0)
}

fn inter_union(pred: &[f64], target: &[f64], weight: impl Iterator<Item = f64>) -> (f64, f64) {
    let mut x = 0.0;
    let mut u = 0.0;
    for ((&p, &t), w) in pred.iter().zip(target).zip(weight) {
        x += w * (p * t);
        u += w * (p + t - p * t);
    }
    (x, u + IOU_EPS)
}

fn check_weights(pred: &[f64], weight: &[f64]) -> Result<(), RasterError> {
    if weight.len() != pred.len() {
        return Err(RasterError::LengthMismatch {
            what: "weight",
            expected: pred.len(),
            got: weight.len(),
        });
    }
    match weight.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
        Some(index) => Err(RasterError::InvalidWeight {
            index,
            value: weight[index],
        }),
        None => Ok(()),
    }
}

fn check(pred: &[f64], target: &[f64]) -> Result<(), RasterError> {
    if pred.len() != target.len() {
        return Err(RasterError::LengthMismatch {
            what: "target",
            expected: pred.len(),
            got: target.len(),
        });
    }
    Ok(())
}

/// Soft IoU and its gradient: writes `scale · ∂IoU/∂pred` into `d_pred` and returns the IoU.
/// For the batch loss `1 − mean IoU`, pass `scale = −1/B`.
///
/// ```
/// use soft_raster::{soft_iou, soft_iou_backward};
/// let (p, t) = ([0.8, 0.3, 0.1], [1.0, 0.0, 1.0]);
/// let mut d = [0.0; 3];
/// let iou = soft_iou_backward(&p, &t, 1.0, &mut d)?;
/// assert_eq!(iou, soft_iou(&p, &t)?);
/// // ∂IoU/∂p₀ against a central difference.
/// let e = 1e-7;
/// let fd = (soft_iou(&[0.8 + e, 0.3, 0.1], &t)? - soft_iou(&[0.8 - e, 0.3, 0.1], &t)?) / (2.0 * e);
/// assert!((fd - d[0]).abs() < 1e-6);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn soft_iou_backward(
    pred: &[f64],
    target: &[f64],
    scale: f64,
    d_pred: &mut [f64],
) -> Result<f64, RasterError> {
    check(pred, target)?;
    backward(pred, target, ones(), scale, d_pred)
}

/// [`soft_iou_weighted`] and its gradient: writes `scale · ∂IoU_W/∂pred` into `d_pred` and
/// returns the weighted IoU.
///
/// ```
/// use soft_raster::{soft_iou_weighted, soft_iou_weighted_backward};
/// let (p, t, w) = ([0.8, 0.3, 0.1], [1.0, 0.0, 1.0], [1.0, 4.0, 0.5]);
/// let mut d = [0.0; 3];
/// let iou = soft_iou_weighted_backward(&p, &t, &w, 1.0, &mut d)?;
/// assert_eq!(iou, soft_iou_weighted(&p, &t, &w)?);
/// let e = 1e-7;
/// let f = |p1: f64| soft_iou_weighted(&[0.8, p1, 0.1], &t, &w).unwrap();
/// assert!(((f(0.3 + e) - f(0.3 - e)) / (2.0 * e) - d[1]).abs() < 1e-6);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn soft_iou_weighted_backward(
    pred: &[f64],
    target: &[f64],
    weight: &[f64],
    scale: f64,
    d_pred: &mut [f64],
) -> Result<f64, RasterError> {
    check(pred, target)?;
    check_weights(pred, weight)?;
    backward(pred, target, weight.iter().copied(), scale, d_pred)
}

fn backward(
    pred: &[f64],
    target: &[f64],
    weight: impl Iterator<Item = f64> + Clone,
    scale: f64,
    d_pred: &mut [f64],
) -> Result<f64, RasterError> {
    if d_pred.len() != pred.len() {
        return Err(RasterError::LengthMismatch {
            what: "d_pred",
            expected: pred.len(),
            got: d_pred.len(),
        });
    }
    let (x, u) = inter_union(pred, target, weight.clone());
    let inv_u2 = scale / (u * u);
    for ((d, &t), w) in d_pred.iter_mut().zip(target).zip(weight) {
        *d = w * ((t * u - x * (1.0 - t)) * inv_u2);
    }
    Ok(x / u)
}

/// Bilinear resampling of a row-major `sh × sw` image to `dh × dw` with half-pixel centres
/// (PyTorch's `interpolate(..., mode="bilinear", align_corners=False)`, including its clamp
/// of negative source coordinates to the first pixel).
///
/// ```
/// use soft_raster::resample_bilinear;
/// // 2 × 1 → 4 × 1: half-pixel centres, clamped at the ends.
/// let up = resample_bilinear(&[0.0, 1.0], 2, 1, 4, 1)?;
/// assert_eq!(up, vec![0.0, 0.25, 0.75, 1.0]);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn resample_bilinear(
    src: &[f64],
    sw: usize,
    sh: usize,
    dw: usize,
    dh: usize,
) -> Result<Vec<f64>, RasterError> {
    let mut out = Vec::with_capacity(dw * dh);
    resample_bilinear_into(src, sw, sh, dw, dh, &mut out)?;
    Ok(out)
}

/// [`resample_bilinear`] into a reused buffer (cleared first).
///
/// ```
/// use soft_raster::resample_bilinear_into;
/// let mut out = vec![9.0; 7]; // cleared first
/// resample_bilinear_into(&[0.0, 1.0, 1.0, 0.0], 2, 2, 1, 1, &mut out)?;
/// assert_eq!(out, vec![0.5]);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn resample_bilinear_into(
    src: &[f64],
    sw: usize,
    sh: usize,
    dw: usize,
    dh: usize,
    out: &mut Vec<f64>,
) -> Result<(), RasterError> {
    crate::validate_size(sw, sh)?;
    crate::validate_size(dw, dh)?;
    if src.len() != sw * sh {
        return Err(RasterError::LengthMismatch {
            what: "src",
            expected: sw * sh,
            got: src.len(),
        });
    }
    let axis = |i: usize, s: usize, d: usize| -> (usize, usize, f64) {
        let x = ((i as f64 + 0.5) * s as f64 / d as f64 - 0.5).max(0.0);
        let i0 = (x.floor() as usize).min(s - 1);
        let i1 = (i0 + 1).min(s - 1);
        (i0, i1, x - i0 as f64)
    };
    out.clear();
    for r in 0..dh {
        let (r0, r1, fr) = axis(r, sh, dh);
        for c in 0..dw {
            let (c0, c1, fc) = axis(c, sw, dw);
            let top = src[r0 * sw + c0] * (1.0 - fc) + src[r0 * sw + c1] * fc;
            let bot = src[r1 * sw + c0] * (1.0 - fc) + src[r1 * sw + c1] * fc;
            out.push(top * (1.0 - fr) + bot * fr);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_identical_masks_is_one() {
        let m = [1.0, 0.0, 1.0, 1.0];
        assert!((soft_iou(&m, &m).unwrap() - 1.0).abs() < 1e-6);
        assert!(soft_iou(&[0.0, 1.0], &[1.0, 0.0]).unwrap().abs() < 1e-12);
    }

    #[test]
    fn iou_gradient_matches_finite_differences() {
        let p = [0.2, 0.7, 0.9, 0.1, 0.5];
        let t = [0.0, 1.0, 0.8, 0.3, 1.0];
        let mut d = [0.0; 5];
        soft_iou_backward(&p, &t, 1.0, &mut d).unwrap();
        for i in 0..5 {
            let h = 1e-6;
            let mut pp = p;
            pp[i] += h;
            let mut pm = p;
            pm[i] -= h;
            let fd = (soft_iou(&pp, &t).unwrap() - soft_iou(&pm, &t).unwrap()) / (2.0 * h);
            assert!((fd - d[i]).abs() < 1e-8, "{i}: {fd} vs {}", d[i]);
        }
    }

    #[test]
    fn bilinear_upsampling_matches_pytorch_corners() {
        // 2×2 → 4×4: PyTorch gives row 0 = [1, 1.25, 1.75, 2] for src [[1, 2], [3, 4]].
        let out = resample_bilinear(&[1.0, 2.0, 3.0, 4.0], 2, 2, 4, 4).unwrap();
        let row0 = &out[0..4];
        for (a, b) in row0.iter().zip([1.0, 1.25, 1.75, 2.0]) {
            assert!((a - b).abs() < 1e-12, "{row0:?}");
        }
        assert!((out[15] - 4.0).abs() < 1e-12);
        assert!(resample_bilinear(&[1.0], 2, 2, 4, 4).is_err());
    }
}
