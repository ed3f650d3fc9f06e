//! Agreement of binary masks: pixel accuracy, IoU, precision, recall, F1.

use crate::MetricsError;

/// Foreground mask of an image: `value ≥ t` (MNIST's convention is `t = 0.5` on [0, 1]).
///
/// ```
/// use mesh_metrics::threshold;
/// assert_eq!(threshold(&[0.2f32, 0.5, 0.9], 0.5), vec![false, true, true]);
/// ```
pub fn threshold<T: Copy + Into<f64>>(values: &[T], t: f64) -> Vec<bool> {
    values.iter().map(|&v| v.into() >= t).collect()
}

/// Confusion counts and the derived scores.
///
/// ```
/// use mesh_metrics::image_agreement;
/// let a = image_agreement(&[true, true, false, false], &[true, false, true, false])?;
/// assert_eq!((a.true_positive, a.false_positive, a.false_negative, a.true_negative), (1, 1, 1, 1));
/// assert_eq!((a.pixel_accuracy, a.precision, a.recall, a.f1), (0.5, 0.5, 0.5, 0.5));
/// # Ok::<(), mesh_metrics::MetricsError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Agreement {
    /// Predicted and true.
    pub true_positive: usize,
    /// Predicted, not true.
    pub false_positive: usize,
    /// True, not predicted.
    pub false_negative: usize,
    /// Neither.
    pub true_negative: usize,
    /// (TP + TN)/all.
    pub pixel_accuracy: f64,
    /// TP/(TP + FP + FN); 1 when both masks are empty.
    pub iou: f64,
    /// TP/(TP + FP); 1 when nothing is predicted.
    pub precision: f64,
    /// TP/(TP + FN); 1 when nothing is true.
    pub recall: f64,
    /// Harmonic mean of precision and recall; 0 when both are 0.
    pub f1: f64,
}

/// Agreement of a predicted mask with a ground-truth mask of the same size.
///
/// ```
/// use mesh_metrics::{MetricsError, image_agreement};
/// let a = image_agreement(&[false; 4], &[false; 4])?;
/// assert_eq!(a.iou, 1.0); // both empty
/// assert!(matches!(image_agreement(&[true], &[true, false]), Err(MetricsError::LengthMismatch { .. })));
/// # Ok::<(), MetricsError>(())
/// ```
pub fn image_agreement(pred: &[bool], truth: &[bool]) -> Result<Agreement, MetricsError> {
    if pred.len() != truth.len() {
        return Err(MetricsError::LengthMismatch {
            what: "truth mask",
            expected: pred.len(),
            got: truth.len(),
        });
    }
    let (mut tp, mut fp, mut fneg, mut tn) = (0, 0, 0, 0);
    for (&p, &t) in pred.iter().zip(truth) {
        match (p, t) {
            (true, true) => tp += 1,
            (true, false) => fp += 1,
            (false, true) => fneg += 1,
            (false, false) => tn += 1,
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    let precision = ratio(tp, tp + fp);
    let recall = ratio(tp, tp + fneg);
    Ok(Agreement {
        true_positive: tp,
        false_positive: fp,
        false_negative: fneg,
        true_negative: tn,
        pixel_accuracy: ratio(tp + tn, pred.len()),
        iou: ratio(tp, tp + fp + fneg),
        precision,
        recall,
        f1: if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        },
    })
}
