//! Every layer's backward against central finite differences in f64, over random shapes and
//! values: parameters and inputs, with L = Σ w ⊙ y for a fixed dense weight w.

use meshformer::Layout;
use meshformer::geometry_head::{GeometryHead, GeometryHeadCache};
use meshformer::layers::attention::{Attention, AttentionCache};
use meshformer::layers::blocks::{
    DecoderBlock, DecoderBlockCache, EncoderBlock, EncoderBlockCache,
};
use meshformer::layers::gelu::{gelu_backward, gelu_forward};
use meshformer::layers::layer_norm::{LayerNorm, LayerNormCache};
use meshformer::layers::linear::Linear;
use meshformer::layers::local_attention::Neighbourhood;
use meshformer::layers::mlp::{Mlp, MlpCache};
use ndarray::Array2;
use proptest::prelude::*;
use std::sync::Arc;

fn values(n: usize, seed: u64, scale: f64) -> Vec<f64> {
    let mut s = seed.wrapping_add(0x9E3779B97F4A7C15);
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * scale
        })
        .collect()
}

fn mat(r: usize, c: usize, seed: u64) -> Array2<f64> {
    Array2::from_shape_vec((r, c), values(r * c, seed, 1.0)).unwrap()
}

fn weighted(y: &Array2<f64>, w: &Array2<f64>) -> f64 {
    (y * w).sum()
}

/// Checks ∂L/∂params and ∂L/∂inputs of `fwd` against `bwd` (which must return the gradient
/// of every input, given ∂L/∂y and accumulating parameter gradients).
fn check(
    params: &[f64],
    inputs: &[Array2<f64>],
    fwd: &dyn Fn(&[f64], &[Array2<f64>]) -> Array2<f64>,
    bwd: &dyn Fn(&[f64], &mut [f64], &[Array2<f64>], &Array2<f64>) -> Vec<Array2<f64>>,
) -> Result<(), TestCaseError> {
    let y = fwd(params, inputs);
    let w = mat(y.nrows(), y.ncols(), 99);
    let mut g = vec![0.0; params.len()];
    let dx = bwd(params, &mut g, inputs, &w);
    let h = 1e-6;
    let tol = |fd: f64| 1e-5 * (1.0 + fd.abs());
    let stride = (params.len() / 40).max(1);
    for i in (0..params.len()).step_by(stride) {
        let (mut pp, mut pm) = (params.to_vec(), params.to_vec());
        pp[i] += h;
        pm[i] -= h;
        let fd = (weighted(&fwd(&pp, inputs), &w) - weighted(&fwd(&pm, inputs), &w)) / (2.0 * h);
        prop_assert!((fd - g[i]).abs() < tol(fd), "param {i}: {} vs {fd}", g[i]);
    }
    for (k, x) in inputs.iter().enumerate() {
        let stride = (x.len() / 30).max(1);
        for j in (0..x.len()).step_by(stride) {
            let (mut ip, mut im) = (inputs.to_vec(), inputs.to_vec());
            ip[k].as_slice_mut().unwrap()[j] += h;
            im[k].as_slice_mut().unwrap()[j] -= h;
            let fd =
                (weighted(&fwd(params, &ip), &w) - weighted(&fwd(params, &im), &w)) / (2.0 * h);
            let a = dx[k].as_slice().unwrap()[j];
            prop_assert!((fd - a).abs() < tol(fd), "input {k}[{j}]: {a} vs {fd}");
        }
    }
    Ok(())
}

/// Self-attention's parameter and input gradients.
fn check_self_attention(
    a: &Attention,
    p: &[f64],
    n: usize,
    samples: usize,
    d: usize,
    seed: u64,
) -> Result<(), TestCaseError> {
    check(
        p,
        &[mat(samples * n, d, seed + 1)],
        &|p, x| {
            let mut c = AttentionCache::default();
            a.forward(p, x[0].view(), None, samples, &mut c);
            c.out
        },
        &|p, g, x, dy| {
            let mut c = AttentionCache::default();
            a.forward(p, x[0].view(), None, samples, &mut c);
            a.backward(p, g, &mut c, x[0].view(), None, dy.view());
            vec![c.dx]
        },
    )
}

/// The geometry head's gradients, both outputs at once: y = [vertices | S] (n × (2 + n)).
fn check_head(
    h: &GeometryHead,
    p: &[f64],
    n: usize,
    samples: usize,
    d: usize,
    seed: u64,
) -> Result<(), TestCaseError> {
    let bias = mat(n, 2, seed + 3).mapv(|v| v * 0.5);
    let joined = |v: Array2<f64>, s: Array2<f64>| {
        ndarray::concatenate(ndarray::Axis(1), &[v.view(), s.view()]).unwrap()
    };
    check(
        p,
        &[mat(samples * n, d, seed + 1)],
        &|p, x| {
            let mut c = GeometryHeadCache::default();
            h.forward(p, x[0].view(), bias.view(), samples, &mut c);
            h.surface_full(p, &mut c);
            joined(c.verts, c.surface)
        },
        &|p, g, x, dy| {
            let mut c = GeometryHeadCache::default();
            h.forward(p, x[0].view(), bias.view(), samples, &mut c);
            let dv = dy.slice(ndarray::s![.., 0..2]).to_owned();
            let ds = dy.slice(ndarray::s![.., 2..]).to_owned();
            h.surface_full_backward(p, g, &mut c, ds.view());
            vec![h.backward(p, g, &mut c, dv.view()).to_owned()]
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    #[test]
    fn linear(n in 1usize..6, din in 1usize..14, dout in 1usize..14, seed in 0u64..1000) {
        let mut l = Layout::default();
        let lin = Linear::new(&mut l, "lin", din, dout);
        let p = values(l.len(), seed, 0.7);
        check(&p, &[mat(n, din, seed + 1)],
            &|p, x| { let mut y = Array2::zeros((0, 0)); lin.forward(p, x[0].view(), &mut y); y },
            &|p, g, x, dy| { let mut dx = Array2::zeros((0, 0)); lin.backward(p, g, x[0].view(), dy.view(), &mut dx); vec![dx] })?;
    }

    #[test]
    fn layer_norm(n in 1usize..6, d in 2usize..21, seed in 0u64..1000) {
        // Widths past 8 and 16 reach the eight-lane reductions and their remainders.
        let mut l = Layout::default();
        let ln = LayerNorm::new(&mut l, "ln", d);
        let p = values(l.len(), seed, 1.0);
        check(&p, &[mat(n, d, seed + 1)],
            &|p, x| { let mut c = LayerNormCache::default(); ln.forward(p, x[0].view(), &mut c); c.y },
            &|p, g, x, dy| { let mut c = LayerNormCache::default(); ln.forward(p, x[0].view(), &mut c); ln.backward(p, g, &mut c, dy.view()); vec![c.dx] })?;
    }

    #[test]
    fn gelu(n in 1usize..6, d in 1usize..9, seed in 0u64..1000) {
        check(&[], &[mat(n, d, seed).mapv(|v| v * 3.0)],
            &|_, x| { let mut y = Array2::zeros((0, 0)); gelu_forward(x[0].view(), &mut y); y },
            &|_, _, x, dy| { let mut dx = Array2::zeros((0, 0)); gelu_backward(x[0].view(), dy.view(), &mut dx); vec![dx] })?;
    }

    #[test]
    fn mlp(n in 1usize..5, din in 1usize..6, hid in 1usize..8, dout in 1usize..6, seed in 0u64..1000) {
        let mut l = Layout::default();
        let m = Mlp::new(&mut l, "mlp", din, hid, dout);
        let p = values(l.len(), seed, 0.8);
        check(&p, &[mat(n, din, seed + 1)],
            &|p, x| { let mut c = MlpCache::default(); m.forward(p, x[0].view(), &mut c); c.y },
            &|p, g, x, dy| { let mut c = MlpCache::default(); m.forward(p, x[0].view(), &mut c); m.backward(p, g, &mut c, x[0].view(), dy.view()); vec![c.dx] })?;
    }

    #[test]
    fn attention_cross(n in 1usize..5, m in 1usize..20, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let a = Attention::new(&mut l, "attn", d, heads);
        let p = values(l.len(), seed, 0.8);
        check(&p, &[mat(samples * n, d, seed + 1), mat(samples * m, d, seed + 2)],
            &|p, x| { let mut c = AttentionCache::default(); a.forward(p, x[0].view(), Some(x[1].view()), samples, &mut c); c.out },
            &|p, g, x, dy| {
                let mut c = AttentionCache::default();
                a.forward(p, x[0].view(), Some(x[1].view()), samples, &mut c);
                a.backward(p, g, &mut c, x[0].view(), Some(x[1].view()), dy.view());
                vec![c.dx, c.dmem]
            })?;
    }

    #[test]
    fn attention_self(n in 1usize..12, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let a = Attention::new(&mut l, "attn", d, heads);
        check_self_attention(&a, &values(l.len(), seed, 0.8), n, samples, d, seed)?;
    }

    #[test]
    fn encoder_block(n in 1usize..5, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, hid in 1usize..6, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let b = EncoderBlock::new(&mut l, "enc", d, heads, hid);
        let p = values(l.len(), seed, 0.8);
        check(&p, &[mat(samples * n, d, seed + 1)],
            &|p, x| { let mut c = EncoderBlockCache::default(); b.forward(p, x[0].view(), samples, &mut c); c.out },
            &|p, g, x, dy| {
                let mut c = EncoderBlockCache::default();
                b.forward(p, x[0].view(), samples, &mut c);
                b.backward(p, g, &mut c, dy.view());
                vec![c.dx]
            })?;
    }

    #[test]
    fn decoder_block(n in 1usize..5, m in 1usize..5, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, hid in 1usize..6, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let b = DecoderBlock::new(&mut l, "dec", d, heads, hid);
        let p = values(l.len(), seed, 0.8);
        check(&p, &[mat(samples * n, d, seed + 1), mat(samples * m, d, seed + 2)],
            &|p, x| { let mut c = DecoderBlockCache::default(); b.forward(p, x[0].view(), x[1].view(), samples, &mut c); c.out },
            &|p, g, x, dy| {
                let mut c = DecoderBlockCache::default();
                b.forward(p, x[0].view(), x[1].view(), samples, &mut c);
                let mut dm = Array2::zeros(x[1].raw_dim());
                b.backward(p, g, &mut c, x[1].view(), dy.view(), &mut dm);
                vec![c.dx, dm]
            })?;
    }

    #[test]
    fn geometry_head(n in 2usize..11, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, hid in 1usize..5, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let h = GeometryHead::new(&mut l, "head", d, heads, hid);
        check_head(&h, &values(l.len(), seed, 0.8), n, samples, d, seed)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    #[test]
    fn attention_local(side in 1usize..6, window in 1usize..5, samples in 1usize..4, heads in 1usize..4, dk in 1usize..4, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let nb = Arc::new(Neighbourhood::grid(side, window));
        let a = Attention::new(&mut l, "attn", d, heads).with_neighbourhood(Some(nb));
        check_self_attention(&a, &values(l.len(), seed, 0.8), side * side, samples, d, seed)?;
    }

    #[test]
    fn geometry_head_local(side in 2usize..5, window in 1usize..5, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, hid in 1usize..5, seed in 0u64..1000) {
        let d = heads * dk;
        let mut l = Layout::default();
        let nb = Arc::new(Neighbourhood::grid(side, window));
        let h = GeometryHead::new(&mut l, "head", d, heads, hid).with_neighbourhood(Some(nb));
        check_head(&h, &values(l.len(), seed, 0.8), side * side, samples, d, seed)?;
    }

    /// A window covering the whole grid is global attention: the same outputs and
    /// gradients, and a smaller one differs.
    #[test]
    fn a_window_over_the_whole_grid_is_global_attention(side in 2usize..6, samples in 1usize..3, heads in 1usize..3, dk in 1usize..4, seed in 0u64..1000) {
        let (n, d) = (side * side, heads * dk);
        let mut l = Layout::default();
        let global = Attention::new(&mut l, "attn", d, heads);
        let whole = global.clone().with_neighbourhood(Some(Arc::new(Neighbourhood::grid(side, side + 2))));
        let p = values(l.len(), seed, 0.8);
        let x = mat(samples * n, d, seed + 1);
        let dy = mat(samples * n, d, seed + 2);
        let run = |a: &Attention| {
            let mut c = AttentionCache::default();
            a.forward(&p, x.view(), None, samples, &mut c);
            let mut g = vec![0.0; p.len()];
            a.backward(&p, &mut g, &mut c, x.view(), None, dy.view());
            (c.out, c.dx, g)
        };
        let (a, b) = (run(&global), run(&whole));
        let close = |u: &[f64], v: &[f64]| u.iter().zip(v).all(|(x, y)| (x - y).abs() <= 1e-12 * (1.0 + x.abs()));
        prop_assert!(close(a.0.as_slice().unwrap(), b.0.as_slice().unwrap()));
        prop_assert!(close(a.1.as_slice().unwrap(), b.1.as_slice().unwrap()));
        prop_assert!(close(&a.2, &b.2));
        if side >= 3 {
            let narrow = global.clone().with_neighbourhood(Some(Arc::new(Neighbourhood::grid(side, side - 1))));
            let c = run(&narrow);
            prop_assert!(!close(a.0.as_slice().unwrap(), c.0.as_slice().unwrap()));
        }
    }
}

proptest! {
    /// Each vertex's window: `min(w, side)²` distinct keys, itself among them, within the
    /// window's reach, centred on it wherever the grid leaves room (so shifted only at the
    /// borders), and contiguous rows and columns.
    #[test]
    fn neighbourhoods_are_centred_windows_shifted_at_the_borders(side in 1usize..12, w in 1usize..9) {
        let nb = Neighbourhood::grid(side, w);
        let k = w.min(side);
        prop_assert_eq!(nb.rows(), side * side);
        prop_assert_eq!(nb.per_row(), k * k);
        for i in 0..side * side {
            let (r, c) = ((i / side) as i64, (i % side) as i64);
            let keys = nb.keys(i);
            let mut sorted = keys.to_vec();
            sorted.sort_unstable();
            sorted.dedup();
            prop_assert_eq!(sorted.len(), k * k);
            prop_assert!(keys.contains(&(i as u32)));
            let rows: Vec<i64> = keys.iter().map(|&j| j as i64 / side as i64).collect();
            let cols: Vec<i64> = keys.iter().map(|&j| j as i64 % side as i64).collect();
            let (r0, r1) = (*rows.iter().min().unwrap(), *rows.iter().max().unwrap());
            let (c0, c1) = (*cols.iter().min().unwrap(), *cols.iter().max().unwrap());
            prop_assert_eq!((r1 - r0 + 1, c1 - c0 + 1), (k as i64, k as i64));
            let half = (k / 2) as i64;
            let room = |x: i64| x >= half && x + half < side as i64;
            if room(r) && k % 2 == 1 {
                prop_assert_eq!((r0, r1), (r - half, r + half));
            }
            if room(c) && k % 2 == 1 {
                prop_assert_eq!((c0, c1), (c - half, c + half));
            }
        }
        // A row of window probabilities spreads over the grid: its values at its keys, zero
        // elsewhere.
        let probs = Array2::from_shape_fn((side * side, k * k), |(i, j)| (i * 31 + j * 7) as f64);
        for i in 0..side * side {
            let dense = nb.scatter_row(&probs, i);
            prop_assert_eq!(dense.len(), side * side);
            for (j, &key) in nb.keys(i).iter().enumerate() {
                prop_assert_eq!(dense[key as usize], probs[[i, j]]);
            }
            let outside = (0..side * side).filter(|v| !nb.keys(i).contains(&(*v as u32)));
            for v in outside {
                prop_assert_eq!(dense[v], 0.0);
            }
        }
    }
}
