//! Soft IoU and the bilinear resampler against their definitions.

use proptest::prelude::*;
use soft_raster::{IOU_EPS, RasterError, resample_bilinear, soft_iou};

proptest! {
    /// `IoU = Σpt / (Σ(p + t − pt) + ε)` lies in [0, 1), and identical masks come within
    /// `ε / union` of 1 from below.
    #[test]
    fn soft_iou_is_a_ratio_below_one(
        pt in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 1..64),
    ) {
        let (p, t): (Vec<f64>, Vec<f64>) = pt.into_iter().unzip();
        let iou = soft_iou(&p, &t).unwrap();
        prop_assert!((0.0..1.0).contains(&iou), "{iou}");
        let union: f64 = p.iter().map(|&v| v + v - v * v).sum();
        let same = soft_iou(&p, &p).unwrap();
        let exact: f64 = p.iter().map(|&v| v * v).sum::<f64>() / (union + IOU_EPS);
        prop_assert!((same - exact).abs() <= 1e-12 && same < 1.0, "{same} vs {exact}");
    }

    /// Half-pixel centres: destination pixel `i` samples the source at
    /// `u = (i + ½)·s/d − ½`, clamped to the source's outer centres, so a linear image is
    /// reproduced exactly, and its border value is held beyond them.
    #[test]
    fn bilinear_resampling_reproduces_linear_images(
        (sw, sh, dw, dh) in (2usize..9, 2usize..9, 1usize..17, 1usize..17),
        (a, b, c) in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
    ) {
        let src: Vec<f64> = (0..sw * sh).map(|i| a + b * (i % sw) as f64 + c * (i / sw) as f64).collect();
        let out = resample_bilinear(&src, sw, sh, dw, dh).unwrap();
        prop_assert_eq!(out.len(), dw * dh);
        let at = |i: usize, s: usize, d: usize| {
            ((i as f64 + 0.5) * s as f64 / d as f64 - 0.5).clamp(0.0, (s - 1) as f64)
        };
        for r in 0..dh {
            for col in 0..dw {
                let want = a + b * at(col, sw, dw) + c * at(r, sh, dh);
                prop_assert!((out[r * dw + col] - want).abs() < 1e-12, "({r}, {col}): {} vs {want}", out[r * dw + col]);
            }
        }
        prop_assert_eq!(
            resample_bilinear(&src[1..], sw, sh, dw, dh),
            Err(RasterError::LengthMismatch { what: "src", expected: sw * sh, got: sw * sh - 1 })
        );
    }
}
