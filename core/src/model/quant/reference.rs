#![allow(clippy::needless_range_loop)] // index loops on purpose: the reference reads like the maths
//! Plain scalar references of the integer kernels, in `i64`, written from the definitions
//! and independently of `fixed.rs` / `kernels.rs` / `qmlp.rs`. Tests only.

use super::fixed::Requant;
use super::qmlp::{QCodeBias, QMlp};
use std::vec;
use std::vec::Vec;

/// gemmlowp's SaturatingRoundingDoublingHighMul, verbatim: nudge, then truncating division.
pub fn srdhm_ref(a: i32, b: i32) -> i32 {
    let overflow = a == b && a == i32::MIN;
    let ab: i64 = i64::from(a) * i64::from(b);
    let nudge: i64 = if ab >= 0 { 1 << 30 } else { 1 - (1 << 30) };
    let high = (ab + nudge) / (1i64 << 31); // `/` truncates toward zero, as in C
    if overflow {
        i32::MAX
    } else {
        i32::try_from(high).unwrap()
    }
}

/// x / 2^e rounded to nearest, ties away from zero, from the definition.
pub fn rdbpot_ref(x: i32, e: u32) -> i32 {
    let x = i64::from(x);
    if e == 0 {
        return i32::try_from(x).unwrap();
    }
    let half = 1i64 << (e - 1);
    let q = if x >= 0 {
        (x + half) >> e
    } else {
        -((-x + half) >> e)
    };
    i32::try_from(q).unwrap()
}

/// Requantise and clamp.
pub fn requant_ref(acc: i64, r: Requant, qmax: i16) -> i16 {
    let acc = i32::try_from(acc).expect("accumulator left i32");
    let v = rdbpot_ref(srdhm_ref(acc, r.multiplier), u32::from(r.shift));
    let q = i32::from(qmax);
    i16::try_from(v.max(-q).min(q)).unwrap()
}

/// `bias[j] + sum_i x[i] * w[i][j]` in i64, one point.
pub fn matvec_ref(w: &[Vec<i8>], bias: &[i32], x: &[i16]) -> Vec<i64> {
    (0..bias.len())
        .map(|j| {
            let mut s = i64::from(bias[j]);
            for i in 0..x.len() {
                s += i64::from(x[i]) * i64::from(w[i][j]);
            }
            s
        })
        .collect()
}

/// `sum_j w[i][j] * g[j]` in i64, one point.
pub fn dot_ref(w: &[Vec<i8>], g: &[i16]) -> Vec<i64> {
    w.iter()
        .map(|row| {
            (0..g.len())
                .map(|j| i64::from(row[j]) * i64::from(g[j]))
                .sum()
        })
        .collect()
}

fn rows<const H: usize>(w: &[[i8; H]]) -> Vec<Vec<i8>> {
    w.iter().map(|r| r.to_vec()).collect()
}

/// Largest |accumulator| seen by the reference passes (the overflow bound's witness).
pub static MAX_ACC: std::sync::atomic::AtomicI64 = std::sync::atomic::AtomicI64::new(0);

fn note(v: &[i64]) {
    for &a in v {
        MAX_ACC.fetch_max(a.abs(), std::sync::atomic::Ordering::Relaxed);
    }
}

/// What [`point_ref`] returns.
pub type PointRef = (f32, Vec<Vec<i16>>, [f32; 3], Vec<f32>, Vec<f32>);

/// One point through the model: (f, pre-activations y1..y4, dp, dz by the integer path,
/// dz by the f32 path).
pub fn point_ref<const L: usize, const H: usize>(
    q: &QMlp<L, H>,
    cb: &QCodeBias<H>,
    p: [f32; 3],
) -> PointRef {
    let qf = f32::from(q.qmax);
    let xq: Vec<i16> = p
        .iter()
        .map(|&v| (v / q.in_scale).round().clamp(-qf, qf) as i16)
        .collect();
    let acc = matvec_ref(&rows(&q.w1p), &cb.0, &xq);
    note(&acc);
    let mut y: Vec<i16> = acc
        .iter()
        .zip(q.req1.iter())
        .map(|(&a, &r)| requant_ref(a, r, q.qmax))
        .collect();
    let mut ys = vec![y.clone()];
    for l in 0..3 {
        let x: Vec<i16> = y.iter().map(|&v| v.max(0)).collect();
        let acc = matvec_ref(&rows(&q.w[l]), &q.b[l], &x);
        note(&acc);
        y = acc
            .iter()
            .zip(q.req[l].iter())
            .map(|(&a, &r)| requant_ref(a, r, q.qmax))
            .collect();
        ys.push(y.clone());
    }
    let mut out = i64::from(q.b5);
    for j in 0..H {
        out += i64::from(y[j].max(0)) * i64::from(q.w5[j]);
    }
    note(&[out]);
    let f = i32::try_from(out).unwrap() as f32 * q.out_scale;
    // Backward.
    let mut g: Vec<i16> = (0..H)
        .map(|j| if ys[3][j] > 0 { q.g_top[j] } else { 0 })
        .collect();
    let mut acc1 = Vec::new();
    for (stage, l) in [2usize, 1, 0].into_iter().enumerate() {
        let acc = dot_ref(&rows(&q.w[l]), &g);
        note(&acc);
        g = (0..H)
            .map(|i| {
                if ys[l][i] > 0 {
                    requant_ref(acc[i], q.bwd_req[stage][i], q.qmax)
                } else {
                    0
                }
            })
            .collect();
        acc1 = acc;
    }
    let dpa = dot_ref(&rows(&q.w1p), &g);
    let dp = [0, 1, 2].map(|d| i32::try_from(dpa[d]).unwrap() as f32 * q.grad_scale[0]);
    let gz: Vec<i16> = (0..H)
        .map(|i| {
            if ys[0][i] > 0 {
                requant_ref(acc1[i], q.dz_req[i], q.qmax)
            } else {
                0
            }
        })
        .collect();
    let dza = dot_ref(&rows(&q.w1z), &gz);
    note(&dza);
    let dz = dza
        .iter()
        .map(|&a| i32::try_from(a).unwrap() as f32 * q.dz_scale)
        .collect();
    let h: Vec<f32> = (0..H)
        .map(|j| {
            if ys[0][j] > 0 {
                (i32::try_from(acc1[j]).unwrap() as f32 * q.grad_scale[1]) * q.s1z[j]
            } else {
                0.0
            }
        })
        .collect();
    let dzf = (0..L)
        .map(|k| {
            let mut s = 0.0f32;
            for j in 0..H {
                s += f32::from(q.w1z[k][j]) * h[j];
            }
            s
        })
        .collect();
    (f, ys, dp, dz, dzf)
}
