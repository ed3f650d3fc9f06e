//! Forward behaviour: culling bound, shift equivariance, the per-pixel face limit, the hard
//! rasterizer's tie rule, and bad input.

use soft_raster::{
    DistanceMode, RasterError, SoftOptions, SoftRaster, hard_coverage, hard_mask, pixel_center,
};

fn opts(w: usize, h: usize, eps: f64) -> SoftOptions {
    SoftOptions::DEFAULT
        .with_size(w, h)
        .with_sigma(0.03)
        .with_distance(DistanceMode::Euclidean)
        .with_epsilon(eps)
}

fn random_mesh(seed: u64, n: usize) -> (Vec<[f64; 2]>, Vec<[u32; 3]>, Vec<f64>) {
    let mut s = seed;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let v: Vec<[f64; 2]> = (0..3 * n).map(|_| [next(), next()]).collect();
    let f: Vec<[u32; 3]> = (0..n as u32)
        .map(|k| [3 * k, 3 * k + 1, 3 * k + 2])
        .collect();
    let l: Vec<f64> = (0..n).map(|_| 4.0 * next()).collect();
    (v, f, l)
}

/// The signed distance (negative inside) from `p` to the triangle `t`, the slow way.
fn signed_distance(p: [f64; 2], t: [[f64; 2]; 3]) -> f64 {
    let mut d2 = f64::INFINITY;
    let mut sides = [0.0; 3];
    for i in 0..3 {
        let (a, b) = (t[i], t[(i + 1) % 3]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let w = [p[0] - a[0], p[1] - a[1]];
        let s = ((w[0] * e[0] + w[1] * e[1]) / (e[0] * e[0] + e[1] * e[1])).clamp(0.0, 1.0);
        d2 = d2.min((w[0] - s * e[0]).powi(2) + (w[1] - s * e[1]).powi(2));
        sides[i] = e[0] * w[1] - e[1] * w[0];
    }
    let inside = sides.iter().all(|&c| c >= 0.0) || sides.iter().all(|&c| c <= 0.0);
    if inside { -d2.sqrt() } else { d2.sqrt() }
}

#[test]
fn culling_keeps_exactly_the_pairs_whose_alpha_reaches_epsilon() {
    // The bounding boxes, bands and spans only save work: the image and the pair count
    // are those of testing α = g·sigmoid(−D/σ) ≥ ε at every pixel of every face.
    for (mode, sigma) in [
        (DistanceMode::Euclidean, 0.03),
        (DistanceMode::SignedSquared, 0.002),
    ] {
        for seed in 0..4 {
            let (v, f, l) = random_mesh(seed, 12);
            let (w, h, eps) = (32, 24, 1e-4);
            let o = opts(w, h, eps).with_distance(mode).with_sigma(sigma);
            let mut r = SoftRaster::new(o).unwrap();
            let got = r.forward(&v, &f, &l).unwrap().to_vec();
            let sig = |x: f64| 1.0 / (1.0 + (-x).exp());
            let (mut want, mut pairs) = (vec![0.0; w * h], 0);
            for (p, out) in want.iter_mut().enumerate() {
                let c = pixel_center(p / w, p % w, w, h);
                let mut clear = 1.0;
                for (face, &logit) in f.iter().zip(&l) {
                    let d = signed_distance(c, face.map(|i| v[i as usize]));
                    let d = if mode == DistanceMode::Euclidean {
                        d
                    } else {
                        d * d.abs()
                    };
                    let alpha = sig(logit) * sig(-d / sigma);
                    if alpha >= eps && alpha > 0.0 {
                        clear *= 1.0 - alpha;
                        pairs += 1;
                    }
                }
                *out = 1.0 - clear;
            }
            assert_eq!(r.pair_count(), pairs, "{mode:?} seed {seed}: pairs");
            for (p, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (a - b).abs() < 1e-9,
                    "{mode:?} seed {seed} pixel {p}: {a} vs {b}"
                );
            }
            // With a face limit of 2: the two largest α of each pixel, as ranked by α itself.
            let mut lim = SoftRaster::new(o.with_max_faces_per_pixel(Some(2))).unwrap();
            let got = lim.forward(&v, &f, &l).unwrap();
            for (p, &a) in got.iter().enumerate() {
                let c = pixel_center(p / w, p % w, w, h);
                let mut alphas: Vec<f64> = f
                    .iter()
                    .zip(&l)
                    .map(|(face, &logit)| {
                        let d = signed_distance(c, face.map(|i| v[i as usize]));
                        let d = if mode == DistanceMode::Euclidean {
                            d
                        } else {
                            d * d.abs()
                        };
                        sig(logit) * sig(-d / sigma)
                    })
                    .filter(|&alpha| alpha >= eps)
                    .collect();
                alphas.sort_by(|x, y| y.total_cmp(x));
                let b = 1.0 - alphas.iter().take(2).map(|x| 1.0 - x).product::<f64>();
                assert!(
                    (a - b).abs() < 1e-9,
                    "{mode:?} seed {seed} pixel {p}, limit 2: {a} vs {b}"
                );
            }
        }
    }
}

#[test]
fn visited_pairs_are_the_columns_of_each_span() {
    // One row of 8 pixels and a small face at its right end: the visited count is at most
    // the row, and at least the kept pairs.
    let o = opts(8, 1, 1e-4).with_sigma(0.01);
    let mut r = SoftRaster::new(o).unwrap();
    r.forward(
        &[[0.5, -1.0], [0.9, -1.0], [0.7, 1.0]],
        &[[0, 1, 2]],
        &[4.0],
    )
    .unwrap();
    assert!(r.pair_count() > 0);
    assert!(
        r.pair_count() <= r.visited_count() && r.visited_count() <= 8,
        "{}",
        r.visited_count()
    );
}

#[test]
fn culled_and_unculled_images_agree_within_the_documented_bound() {
    for seed in 0..5 {
        let (v, f, l) = random_mesh(seed, 12);
        let eps = 1e-4;
        let mut full = SoftRaster::new(opts(32, 32, 0.0)).unwrap();
        let a = full.forward(&v, &f, &l).unwrap().to_vec();
        let mut culled = SoftRaster::new(opts(32, 32, eps)).unwrap();
        let b = culled.forward(&v, &f, &l).unwrap().to_vec();
        assert!(culled.pair_count() < full.pair_count());
        let bound = f.len() as f64 * eps;
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst <= bound, "seed {seed}: {worst} > {bound}");
        assert!(
            worst > 0.0,
            "culling dropped nothing: the comparison is vacuous"
        );
    }
}

#[test]
fn shifting_vertices_by_one_pixel_shifts_the_image_by_one_pixel() {
    let (w, h) = (20, 16);
    let v = vec![[-0.5, -0.4], [0.3, -0.2], [-0.1, 0.5]];
    let f = [[0, 1, 2]];
    let mut r = SoftRaster::new(opts(w, h, 0.0)).unwrap();
    let a = r.forward(&v, &f, &[1.0]).unwrap().to_vec();
    let (dx, dy) = (2.0 / w as f64, 2.0 / h as f64);
    let shifted: Vec<[f64; 2]> = v.iter().map(|p| [p[0] + dx, p[1] + dy]).collect();
    let b = r.forward(&shifted, &f, &[1.0]).unwrap().to_vec();
    for row in 1..h {
        for col in 1..w {
            let (x, y) = (a[(row - 1) * w + col - 1], b[row * w + col]);
            assert!((x - y).abs() < 1e-9, "({row},{col}): {x} vs {y}");
        }
    }
}

#[test]
fn face_limit_keeps_the_largest_alpha() {
    let v = [[-0.9, -0.9], [0.9, -0.9], [0.0, 0.9]];
    let f = [[0, 1, 2], [0, 1, 2]];
    let mut o = opts(8, 8, 0.0);
    o.max_faces_per_pixel = Some(1);
    let mut r = SoftRaster::new(o).unwrap();
    let one = r.forward(&v, &f, &[2.0, -1.0]).unwrap().to_vec();
    let mut single = SoftRaster::new(opts(8, 8, 0.0)).unwrap();
    let best = single.forward(&v, &f[..1], &[2.0]).unwrap().to_vec();
    assert_eq!(one, best);
}

#[test]
fn hard_raster_golden_square() {
    // [-0.5, 0.5]² as two triangles on 8×8: centres at ±0.125, ±0.375 are inside: 16 pixels.
    let v = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]];
    let cov = hard_coverage(&v, &[[0, 1, 2], [0, 2, 3]], None, 8, 8).unwrap();
    assert_eq!(cov.iter().sum::<u32>(), 16);
    assert!(cov.iter().all(|&c| c <= 1));
    // A triangle: half the square, centres on the diagonal are owned by one side only.
    let tri = hard_mask(&v, &[[0, 1, 2]], None, 8, 8).unwrap();
    let other = hard_mask(&v, &[[0, 2, 3]], None, 8, 8).unwrap();
    assert_eq!(
        tri.iter().filter(|&&b| b).count() + other.iter().filter(|&&b| b).count(),
        16
    );
}

#[test]
fn shared_edge_tiling_covers_every_pixel_once() {
    // A 4×4 grid of squares, each split along a diagonal chosen by parity, vertices exactly
    // on pixel centres (so centres lie on edges and vertices).
    let (w, h) = (16, 16);
    let c = |i: usize| pixel_center(0, 1 + 4 * i - 1, w, h)[0].max(-1.0);
    let xs: Vec<f64> = (0..5).map(|i| if i == 0 { -1.0 } else { c(i) }).collect();
    let mut v = Vec::new();
    for r in 0..5 {
        for q in 0..5 {
            v.push([xs[q], xs[r]]);
        }
    }
    let id = |r: usize, q: usize| (r * 5 + q) as u32;
    let mut f = Vec::new();
    for r in 0..4 {
        for q in 0..4 {
            let (a, b, cc, d) = (id(r, q), id(r, q + 1), id(r + 1, q + 1), id(r + 1, q));
            if (r + q) % 2 == 0 {
                f.push([a, b, cc]);
                f.push([a, cc, d]);
            } else {
                f.push([a, b, d]);
                f.push([b, cc, d]);
            }
        }
    }
    // Mirrored too, so that centres on an edge go to the face on either side (the tie rule
    // is not symmetric) and half the runs hold clockwise faces.
    for s in [[1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]] {
        let v: Vec<[f64; 2]> = v.iter().map(|p| [s[0] * p[0], s[1] * p[1]]).collect();
        let cov = hard_coverage(&v, &f, None, w, h).unwrap();
        let per_face = soft_raster::face_coverage(&v, &f, w, h).unwrap();
        assert_eq!(per_face.iter().sum::<u32>(), cov.iter().sum::<u32>());
        let inside = |x: f64, k: usize| {
            let (a, b) = (s[k] * xs[0], s[k] * xs[4]);
            x > a.min(b) && x < a.max(b)
        };
        for row in 0..h {
            for col in 0..w {
                let p = pixel_center(row, col, w, h);
                let k = cov[row * w + col];
                assert!(k <= 1, "{s:?}: pixel ({row},{col}) counted {k} times");
                if inside(p[0], 0) && inside(p[1], 1) {
                    assert_eq!(
                        k, 1,
                        "{s:?}: interior pixel ({row},{col}) at {p:?} not covered"
                    );
                }
            }
        }
    }
}

#[test]
fn bad_input_gets_typed_errors() {
    let mut r = SoftRaster::new(opts(8, 8, 0.0)).unwrap();
    let v = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    assert!(matches!(
        r.forward(
            &[[f64::NAN, 0.0], [1.0, 0.0], [0.0, 1.0]],
            &[[0, 1, 2]],
            &[0.0]
        ),
        Err(RasterError::NonFiniteVertex { index: 0, .. })
    ));
    assert!(matches!(
        r.forward(&v, &[[0, 1, 2]], &[f64::INFINITY]),
        Err(RasterError::NonFiniteLogit { index: 0, .. })
    ));
    assert!(matches!(
        r.forward(&v, &[[0, 1, 7]], &[0.0]),
        Err(RasterError::FaceIndexOutOfRange {
            face: 0,
            vertex: 7,
            vertices: 3
        })
    ));
    assert!(matches!(
        r.forward(&v, &[[0, 1, 2]], &[]),
        Err(RasterError::LengthMismatch { .. })
    ));
    assert!(matches!(
        SoftRaster::new(opts(0, 8, 0.0)),
        Err(RasterError::InvalidImageSize { .. })
    ));
    let mut o = opts(8, 8, 0.0);
    o.sigma = 0.0;
    assert!(matches!(
        SoftRaster::new(o),
        Err(RasterError::InvalidSigma(_))
    ));
    o.sigma = 0.1;
    o.epsilon = 1.0;
    assert!(matches!(
        SoftRaster::new(o),
        Err(RasterError::InvalidEpsilon(_))
    ));
    let mut fresh = SoftRaster::new(opts(8, 8, 0.0)).unwrap();
    assert!(matches!(
        fresh.backward(&[0.0; 64], &mut [[0.0; 2]; 3], &mut [0.0]),
        Err(RasterError::NoForward)
    ));
    fresh.forward(&v, &[[0, 1, 2]], &[0.0]).unwrap();
    let mut d_image = [0.0; 64];
    d_image[41] = f64::NAN;
    let err = fresh.backward(&d_image, &mut [[0.0; 2]; 3], &mut [0.0]);
    assert!(
        matches!(err, Err(RasterError::NonFiniteImageGradient { index: 41, value }) if value.is_nan()),
        "{err:?}"
    );
    assert!(hard_mask(&v, &[[0, 1, 2]], None, 0, 4).is_err());
    // Empty meshes are fine: an empty image.
    assert!(r.forward(&[], &[], &[]).unwrap().iter().all(|&x| x == 0.0));
}

/// Two faces sharing an edge that runs along a row of pixel centres, with vertices computed
/// the way a pixel-frame mesh is converted to NDC (`−1 + y/14`): the mapped bounding box of
/// the lower face starts a rounding error past the row, and the centres on the edge must
/// still be covered exactly once.
#[test]
fn centres_on_a_shared_edge_along_a_row_are_covered_once() {
    let ndc = |x: f64, y: f64| [-1.0 + x / 14.0, -1.0 + y / 14.0];
    let v = vec![
        ndc(6.958_695_650_432_04, 14.5),
        ndc(8.722_561_001_322_237, 14.5),
        ndc(7.5, 12.011_764_660_127_024),
        ndc(7.254_437_846_939_361, 16.5),
    ];
    let faces = [[1, 0, 2], [0, 1, 3]];
    let count = soft_raster::hard_coverage(&v, &faces, None, 28, 28).unwrap();
    assert_eq!(count[14 * 28 + 7], 1);
    assert_eq!(count[14 * 28 + 8], 1);
}

proptest::proptest! {
    /// Each face's centres, counted by `face_coverage`, add up per face subset to what
    /// `hard_coverage` counts over the pixels with only those faces visible.
    #[test]
    fn face_coverage_adds_up_to_hard_coverage(
        pts in proptest::collection::vec((-1.2f64..1.2, -1.2f64..1.2), 3..12),
        keep in proptest::collection::vec(proptest::bool::ANY, 20),
        side in 1usize..12,
    ) {
        let v: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let n = v.len() as u32;
        let faces: Vec<[u32; 3]> = (0..n).flat_map(|a| [[a, (a + 1) % n, (a + 2) % n]]).collect();
        let visible: Vec<bool> = (0..faces.len()).map(|k| keep[k % keep.len()]).collect();
        let per_face = soft_raster::face_coverage(&v, &faces, side, side + 1).unwrap();
        let per_pixel = hard_coverage(&v, &faces, Some(&visible), side, side + 1).unwrap();
        let shown: u32 = per_face.iter().zip(&visible).filter(|(_, s)| **s).map(|(c, _)| c).sum();
        proptest::prop_assert_eq!(shown, per_pixel.iter().sum::<u32>());
        proptest::prop_assert!(soft_raster::face_coverage(&v, &faces, 0, 3).is_err());
    }

    /// Each centre's owner is the last face that covers it, and a centre no face covers
    /// has none.
    #[test]
    fn centre_faces_names_the_last_face_covering_each_centre(
        pts in proptest::collection::vec((-1.2f64..1.2, -1.2f64..1.2), 3..12),
        side in 1usize..12,
    ) {
        let v: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let n = v.len() as u32;
        let faces: Vec<[u32; 3]> = (0..n).map(|a| [a, (a + 1) % n, (a + 2) % n]).collect();
        let (w, h) = (side, side + 1);
        let mut owner = vec![Some(7)];
        soft_raster::centre_faces_into(&v, &faces, w, h, &mut owner).unwrap();
        proptest::prop_assert_eq!(owner.len(), w * h);
        let alone: Vec<Vec<u32>> = (0..faces.len())
            .map(|k| {
                let only: Vec<bool> = (0..faces.len()).map(|j| j == k).collect();
                hard_coverage(&v, &faces, Some(&only), w, h).unwrap()
            })
            .collect();
        for (pixel, got) in owner.iter().enumerate() {
            let last = (0..faces.len()).rev().find(|&k| alone[k][pixel] == 1);
            proptest::prop_assert_eq!(*got, last.map(|k| k as u32), "pixel {}", pixel);
        }
        proptest::prop_assert!(soft_raster::centre_faces_into(&v, &faces, 3, 0, &mut owner).is_err());
    }
}
