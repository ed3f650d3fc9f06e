#![no_main]
//! Soft rasterization forward and backward on arbitrary meshes: a typed error, or an image
//! in [0, 1] and finite gradients for finite input.
use libfuzzer_sys::fuzz_target;
use soft_raster::{DistanceMode, SoftOptions, SoftRaster, hard_coverage};

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let (head, rest) = data.split_at(4);
    let floats: Vec<f64> = rest
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
        .collect();
    let nv = (head[0] % 8) as usize + 3;
    if floats.len() < 2 * nv {
        return;
    }
    let vertices: Vec<[f64; 2]> = (0..nv)
        .map(|i| [floats[2 * i], floats[2 * i + 1]])
        .collect();
    let nf = (head[1] % 6) as usize;
    let faces: Vec<[u32; 3]> = (0..nf)
        .map(|k| {
            let b = rest.get(k * 3..k * 3 + 3).unwrap_or(&[0, 1, 2]);
            [
                b[0] as u32 % (nv as u32 + 1),
                b[1] as u32 % nv as u32,
                b[2] as u32 % nv as u32,
            ]
        })
        .collect();
    let logits: Vec<f64> = (0..nf)
        .map(|k| floats.get(2 * nv + k).copied().unwrap_or(0.0))
        .collect();
    let opts = SoftOptions::DEFAULT
        .with_size((head[2] % 24) as usize, (head[3] % 24) as usize + 1)
        .with_sigma(if head[2] & 1 == 0 { 0.02 } else { 1e-4 })
        .with_distance(if head[3] & 1 == 0 {
            DistanceMode::Euclidean
        } else {
            DistanceMode::SignedSquared
        })
        .with_epsilon(if head[0] & 0x80 == 0 { 1e-4 } else { 0.0 })
        .with_max_faces_per_pixel(if head[1] & 0x80 == 0 { None } else { Some(2) });
    // The hard raster against a plain barycentric test, away from edges (where the tie rule
    // decides and rounding may differ).
    if let Ok(count) = hard_coverage(&vertices, &faces, None, opts.width, opts.height) {
        let (w, h) = (opts.width, opts.height);
        for (p, &c) in count.iter().enumerate() {
            let q = soft_raster::pixel_center(p / w, p % w, w, h);
            let (mut inside, mut near_edge) = (0u32, false);
            for f in &faces {
                let [a, b, cc] = f.map(|i| vertices[i as usize]);
                let area = (b[0] - a[0]) * (cc[1] - a[1]) - (b[1] - a[1]) * (cc[0] - a[0]);
                // Plain f64 decides the side reliably only for moderate coordinates and
                // faces that are not slivers; elsewhere only the exact predicates know.
                let moderate = [a, b, cc].iter().flatten().all(|x| x.abs() <= 10.0);
                if f[0] == f[1] || f[1] == f[2] || f[2] == f[0] {
                    continue; // a face with a repeated corner covers nothing
                }
                if !moderate || !area.is_finite() || area.abs() < 1e-6 {
                    near_edge = true;
                    continue;
                }
                let e = |u: [f64; 2], v: [f64; 2]| {
                    ((v[0] - u[0]) * (q[1] - u[1]) - (v[1] - u[1]) * (q[0] - u[0])) / area
                };
                let (l0, l1, l2) = (e(b, cc), e(cc, a), e(a, b));
                if [l0, l1, l2]
                    .iter()
                    .any(|l| l.abs() < 1e-6 || !l.is_finite())
                {
                    near_edge = true;
                } else if l0 > 0.0 && l1 > 0.0 && l2 > 0.0 {
                    inside += 1;
                }
            }
            if !near_edge {
                assert_eq!(
                    c, inside,
                    "pixel {p}: hard coverage {c}, barycentric {inside}"
                );
            }
        }
    }
    let Ok(mut r) = SoftRaster::new(opts) else {
        return;
    };
    let Ok(img) = r.forward(&vertices, &faces, &logits) else {
        return;
    };
    assert!(img.iter().all(|v| (0.0..=1.0).contains(v)));
    let d = vec![1.0; opts.width * opts.height];
    let (mut dv, mut dl) = (vec![[0.0; 2]; nv], vec![0.0; nf]);
    r.backward(&d, &mut dv, &mut dl).unwrap();
    // Finite input of moderate size gives finite gradients.
    if vertices.iter().flatten().all(|v| v.abs() < 1e6) {
        assert!(dv.iter().flatten().chain(dl.iter()).all(|g| g.is_finite()));
    }
});
