//! Soft IoU and the bilinear resampler against their definitions.

use proptest::prelude::*;
use soft_raster::{
    IOU_EPS, RasterError, resample_bilinear, soft_iou, soft_iou_backward, soft_iou_weighted,
    soft_iou_weighted_backward,
};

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

    /// The weighted IoU is its definition, `Σ w·p·t / (Σ w·(p + t − p·t) + ε)`; weights
    /// of 1 give the plain IoU and its gradient bit for bit; and its gradient is central
    /// differences' in f64, on random weights with zeros among them.
    #[test]
    fn weighted_soft_iou_and_its_gradient(
        ptw in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, prop_oneof![Just(0.0), Just(1.0), 0.0f64..8.0]), 1..48),
        scale in -2.0f64..2.0,
    ) {
        let p: Vec<f64> = ptw.iter().map(|v| v.0).collect();
        let t: Vec<f64> = ptw.iter().map(|v| v.1).collect();
        let w: Vec<f64> = ptw.iter().map(|v| v.2).collect();
        let iou = soft_iou_weighted(&p, &t, &w).unwrap();
        let x: f64 = (0..p.len()).map(|i| w[i] * p[i] * t[i]).sum();
        let u: f64 = (0..p.len()).map(|i| w[i] * (p[i] + t[i] - p[i] * t[i])).sum();
        prop_assert!((iou - x / (u + IOU_EPS)).abs() <= 1e-12, "{iou} vs {}", x / (u + IOU_EPS));
        let ones = vec![1.0; p.len()];
        prop_assert_eq!(soft_iou_weighted(&p, &t, &ones).unwrap(), soft_iou(&p, &t).unwrap());
        let (mut d1, mut d2) = (vec![0.0; p.len()], vec![0.0; p.len()]);
        soft_iou_weighted_backward(&p, &t, &ones, scale, &mut d1).unwrap();
        soft_iou_backward(&p, &t, scale, &mut d2).unwrap();
        prop_assert_eq!(&d1, &d2);
        let mut d = vec![0.0; p.len()];
        let got = soft_iou_weighted_backward(&p, &t, &w, scale, &mut d).unwrap();
        prop_assert_eq!(got, iou);
        for i in 0..p.len() {
            let h = 1e-6;
            let at = |v: f64| {
                let mut q = p.clone();
                q[i] = v;
                soft_iou_weighted(&q, &t, &w).unwrap()
            };
            let fd = scale * (at(p[i] + h) - at(p[i] - h)) / (2.0 * h);
            let tol = 1e-7 * (1.0 + fd.abs()) / (u + IOU_EPS).min(1.0);
            prop_assert!((fd - d[i]).abs() <= tol, "pixel {i}: {fd} vs {}", d[i]);
        }
    }

    /// A weight that is negative or not finite, or a weight buffer of the wrong length, is
    /// refused by name.
    #[test]
    fn weighted_soft_iou_refuses_bad_weights(
        n in 1usize..16, at in 0usize..16,
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1e-9), -5.0f64..-1e-6],
    ) {
        let (p, t) = (vec![0.5; n], vec![1.0; n]);
        let mut w = vec![1.0; n];
        let index = at % n;
        w[index] = bad;
        let mut d = vec![0.0; n];
        for got in [
            soft_iou_weighted(&p, &t, &w),
            soft_iou_weighted_backward(&p, &t, &w, 1.0, &mut d),
        ] {
            match got {
                Err(RasterError::InvalidWeight { index: i, value }) => {
                    prop_assert_eq!(i, index);
                    prop_assert!(value.to_bits() == bad.to_bits());
                }
                other => prop_assert!(false, "{other:?}"),
            }
        }
        prop_assert_eq!(
            soft_iou_weighted(&p, &t, &w[1..]),
            Err(RasterError::LengthMismatch { what: "weight", expected: n, got: n - 1 })
        );
    }
}
