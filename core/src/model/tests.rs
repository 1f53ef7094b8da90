//! Decoder and blob tests: an independent f64 reference, finite differences, batch
//! independence, and one test per blob error.

use super::*;
use crate::rng::SplitMix64;
use std::boxed::Box;
use std::vec;
use std::vec::Vec;

type M = Mlp<16, 32>;

fn model(seed: u64) -> Box<M> {
    let mut m = Box::new(M::zeroed());
    m.fill_random(seed);
    m
}

/// Plain f64 forward pass, written independently of the f32 kernels.
fn reference(m: &M, p: [f64; 3], z: &[f64]) -> (f64, Vec<Vec<f64>>) {
    let mut pre = Vec::new();
    let mut a: Vec<f64> = (0..32)
        .map(|j| {
            let mut s = f64::from(m.b1[j]);
            for (k, zk) in z.iter().enumerate() {
                s += zk * f64::from(m.w1z[k][j]);
            }
            for (i, pi) in p.iter().enumerate() {
                s += pi * f64::from(m.w1p[i][j]);
            }
            s
        })
        .collect();
    for l in 0..3 {
        pre.push(a.clone());
        let h: Vec<f64> = a.iter().map(|&v| v.max(0.0)).collect();
        a = (0..32)
            .map(|j| {
                f64::from(m.b[l][j]) + (0..32).map(|i| h[i] * f64::from(m.w[l][i][j])).sum::<f64>()
            })
            .collect();
    }
    pre.push(a.clone());
    let out = f64::from(m.b5)
        + a.iter()
            .zip(m.w5.iter())
            .map(|(&v, &w)| v.max(0.0) * f64::from(w))
            .sum::<f64>();
    (out, pre)
}

fn signs(pre: &[Vec<f64>]) -> Vec<bool> {
    pre.iter().flatten().map(|&v| v > 0.0).collect()
}

fn random_case(rng: &mut SplitMix64) -> ([f32; 3], [f32; 16]) {
    let mut p = [0.0f32; 3];
    p.iter_mut().for_each(|v| *v = rng.uniform(-0.6, 0.6));
    let mut z = [0.0f32; 16];
    z.iter_mut().for_each(|v| *v = 0.3 * rng.normal());
    (p, z)
}

fn to64<const N: usize>(a: &[f32; N]) -> [f64; N] {
    a.map(f64::from)
}

#[test]
fn forward_matches_f64_reference() {
    let m = model(1);
    let mut rng = SplitMix64::new(2);
    for _ in 0..200 {
        let (p, z) = random_case(&mut rng);
        let f = m.sdf(&m.code_bias(&z), p);
        let (r, _) = reference(&m, to64(&p), &to64(&z));
        assert!(
            (f64::from(f) - r).abs() <= 1e-5 * (1.0 + r.abs()),
            "{f} vs {r}"
        );
    }
}

#[test]
fn gradients_match_central_differences() {
    let m = model(3);
    let mut rng = SplitMix64::new(4);
    let mut scratch = Scratch::new();
    let h = 1e-6;
    let mut checked = 0;
    for _ in 0..300 {
        let (p, z) = random_case(&mut rng);
        let cb = m.code_bias(&z);
        let mut dz = [0.0f32; 16];
        let g = m.sdf_grad(&cb, p, Some(&mut dz), &mut scratch);
        let (p64, z64) = (to64(&p), to64(&z));
        let (_, pre) = reference(&m, p64, &z64);
        let base = signs(&pre);
        // Skip the rare case where a ReLU switches within +-h (covered by the kink test).
        let fd = |dir: usize, code: bool| -> Option<f64> {
            let (mut pp, mut pm, mut zp, mut zm) = (p64, p64, z64, z64);
            if code {
                zp[dir] += h;
                zm[dir] -= h;
            } else {
                pp[dir] += h;
                pm[dir] -= h;
            }
            let (fp, prep) = reference(&m, pp, &zp);
            let (fm, prem) = reference(&m, pm, &zm);
            (signs(&prep) == base && signs(&prem) == base).then(|| (fp - fm) / (2.0 * h))
        };
        for (i, &a) in g.dp.iter().enumerate() {
            if let Some(d) = fd(i, false) {
                assert!(
                    (f64::from(a) - d).abs() <= 1e-4 * (1.0 + d.abs()),
                    "dp[{i}]: {a} vs {d}"
                );
                checked += 1;
            }
        }
        for (k, &a) in dz.iter().enumerate() {
            if let Some(d) = fd(k, true) {
                assert!(
                    (f64::from(a) - d).abs() <= 1e-4 * (1.0 + d.abs()),
                    "dz[{k}]: {a} vs {d}"
                );
                checked += 1;
            }
        }
    }
    assert!(
        checked > 300 * 19 * 9 / 10,
        "too few smooth checks: {checked}"
    );
}

#[test]
fn gradients_at_relu_switches_equal_a_one_sided_difference() {
    // Put the point exactly where a layer-1 unit switches (pre-activation 0 along x): the
    // analytic gradient (relu'(0) = 0) must equal the one-sided difference from the side where
    // that unit is off, and so match one of the two one-sided differences.
    let m = model(5);
    let mut rng = SplitMix64::new(6);
    let mut scratch = Scratch::new();
    let mut tested = 0;
    for _ in 0..200 {
        let (mut p, z) = random_case(&mut rng);
        let cb = m.code_bias(&z);
        let unit = rng.below(32) as usize;
        let mut a = cb.0[unit];
        for (i, &pi) in p.iter().enumerate().skip(1) {
            a += pi * m.w1p[i][unit];
        }
        let wx = m.w1p[0][unit];
        if wx.abs() < 0.1 {
            continue;
        }
        p[0] = -a / wx;
        if p[0].abs() > 0.7 {
            continue;
        }
        let g = m.sdf_grad(&cb, p, None, &mut scratch);
        let (p64, z64) = (to64(&p), to64(&z));
        // One-sided differences on each linear piece, starting just off the switch so that f32
        // rounding of the switch position cannot put it inside the interval.
        let (d, h) = (1e-6, 1e-4);
        let at = |x: f64| {
            let mut q = p64;
            q[0] = x;
            reference(&m, q, &z64)
        };
        let piece = |a: f64, b: f64| {
            let ((fa, sa), (fb, sb)) = (at(a), at(b));
            (signs(&sa) == signs(&sb)).then(|| (fb - fa) / (b - a))
        };
        let x0 = p64[0];
        let (Some(dl), Some(dr)) = (piece(x0 - d - h, x0 - d), piece(x0 + d, x0 + d + h)) else {
            continue;
        };
        let a = f64::from(g.dp[0]);
        let tol = 1e-4 * (1.0 + a.abs());
        assert!(
            (a - dr).abs() <= tol || (a - dl).abs() <= tol,
            "dp_x {a} vs one-sided {dl} / {dr}"
        );
        tested += 1;
    }
    assert!(tested > 50);
}

#[test]
fn results_do_not_depend_on_batch_size() {
    let m = model(7);
    let mut rng = SplitMix64::new(8);
    let (_, z) = random_case(&mut rng);
    let cb = m.code_bias(&z);
    let pts: Vec<[f32; 3]> = (0..37).map(|_| random_case(&mut rng).0).collect();
    let mut scratch = Scratch::new();
    let mut all = vec![
        SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3]
        };
        pts.len()
    ];
    let mut all_dz = vec![[0.0f32; 16]; pts.len()];
    m.eval_grad(&cb, &pts, &mut all, Some(&mut all_dz), &mut scratch);
    let mut fwd = vec![0.0f32; pts.len()];
    m.eval(&cb, &pts, &mut fwd);
    for (i, p) in pts.iter().enumerate() {
        let mut dz = [0.0f32; 16];
        let one = m.sdf_grad(&cb, *p, Some(&mut dz), &mut scratch);
        assert_eq!(one.sdf.to_bits(), all[i].sdf.to_bits());
        assert_eq!(one.sdf.to_bits(), fwd[i].to_bits());
        assert_eq!(one.dp.map(f32::to_bits), all[i].dp.map(f32::to_bits));
        assert_eq!(dz.map(f32::to_bits), all_dz[i].map(f32::to_bits));
    }
    // Odd chunkings of the same batch.
    for chunk in [1, 3, 5, 8, 13] {
        let mut out = vec![0.0f32; pts.len()];
        for (c, o) in pts.chunks(chunk).zip(out.chunks_mut(chunk)) {
            m.eval(&cb, c, o);
        }
        assert_eq!(
            out.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            fwd.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
}

/// One point through the decoder in f32, every product added: each forward sum from its
/// bias with `i` ascending, each backward sum from 0 with `j` ascending (the kernels' order,
/// without their skipping of units off for a whole block). Returns f, df/dp, df/dz and the
/// hidden layers' on/off pattern. Indexed loops: the order of every sum is the point.
#[allow(clippy::needless_range_loop)]
fn dense_f32(m: &M, cb: &CodeBias<32>, p: [f32; 3]) -> (f32, [f32; 3], [f32; 16], Vec<bool>) {
    let relu = |v: f32| if v > 0.0 { v } else { 0.0 };
    let mut a = [[0.0f32; 32]; 4];
    for j in 0..32 {
        let mut v = cb.0[j];
        v += p[0] * m.w1p[0][j];
        v += p[1] * m.w1p[1][j];
        v += p[2] * m.w1p[2][j];
        a[0][j] = v;
    }
    for l in 0..3 {
        for j in 0..32 {
            let mut v = m.b[l][j];
            for i in 0..32 {
                v += relu(a[l][i]) * m.w[l][i][j];
            }
            a[l + 1][j] = v;
        }
    }
    let mut f = m.b5;
    for j in 0..32 {
        f += relu(a[3][j]) * m.w5[j];
    }
    let mut g: Vec<f32> = (0..32)
        .map(|j| if a[3][j] > 0.0 { m.w5[j] } else { 0.0 })
        .collect();
    for l in [2usize, 1, 0] {
        g = (0..32)
            .map(|i| {
                let mut s = 0.0f32;
                for j in 0..32 {
                    s += m.w[l][i][j] * g[j];
                }
                if a[l][i] > 0.0 {
                    s
                } else {
                    0.0
                }
            })
            .collect();
    }
    let dp = [0, 1, 2].map(|axis| {
        let mut s = 0.0f32;
        for j in 0..32 {
            s += m.w1p[axis][j] * g[j];
        }
        s
    });
    let mut dz = [0.0f32; 16];
    for (k, d) in dz.iter_mut().enumerate() {
        for j in 0..32 {
            *d += m.w1z[k][j] * g[j];
        }
    }
    (f, dp, dz, a.iter().flatten().map(|&v| v > 0.0).collect())
}

#[test]
fn skipping_units_off_for_a_whole_block_keeps_every_bit() {
    let m = model(21);
    let mut rng = SplitMix64::new(22);
    let (_, z) = random_case(&mut rng);
    let cb = m.code_bias(&z);
    // Points in tight clusters of 8 (one block each), as a tracked object's are: many units
    // are off for all of a block's points, so the kernels skip them.
    let mut pts = Vec::new();
    for _ in 0..24 {
        let (c, _) = random_case(&mut rng);
        for _ in 0..8 {
            pts.push(c.map(|v| v + rng.uniform(-0.02, 0.02)));
        }
    }
    let mut out = vec![
        SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3]
        };
        pts.len()
    ];
    let mut dz = vec![[0.0f32; 16]; pts.len()];
    m.eval_grad(&cb, &pts, &mut out, Some(&mut dz), &mut Scratch::new());
    let mut fwd = vec![0.0f32; pts.len()];
    m.eval(&cb, &pts, &mut fwd);
    let (mut skipped, mut units) = (0, 0);
    for (block, b) in pts.chunks(8).enumerate() {
        let refs: Vec<_> = b.iter().map(|&p| dense_f32(&m, &cb, p)).collect();
        for u in 0..4 * 32 {
            units += 1;
            skipped += usize::from(refs.iter().all(|r| !r.3[u]));
        }
        for (k, (f, dp, dzr, _)) in refs.iter().enumerate() {
            let i = block * 8 + k;
            assert_eq!(fwd[i].to_bits(), f.to_bits(), "point {i}: forward");
            assert_eq!(out[i].sdf.to_bits(), f.to_bits(), "point {i}: f");
            assert_eq!(
                out[i].dp.map(f32::to_bits),
                dp.map(f32::to_bits),
                "point {i}"
            );
            assert_eq!(
                dz[i].map(f32::to_bits),
                dzr.map(f32::to_bits),
                "point {i}: dz"
            );
        }
    }
    // The case exercises the skipping: a good share of the units is off for whole blocks.
    assert!(
        skipped * 5 > units,
        "{skipped} of {units} units off for a whole block"
    );
}

fn blob(m: &M) -> Vec<u8> {
    let mut out = vec![0u8; M::BLOB_LEN];
    assert_eq!(m.encode_blob(&mut out), Ok(M::BLOB_LEN));
    out
}

fn reseal(b: &mut [u8]) {
    let n = b.len() - 4;
    let crc = crate::crc32::crc32(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn blob_round_trip() {
    let mut m = model(9);
    m.mean_code[3] = 0.25;
    let b = blob(&m);
    let mut back = Box::new(M::zeroed());
    back.load_blob(&b).expect("valid blob");
    assert_eq!(blob(&back), b);
    assert_eq!(back.mean_code[3], 0.25);
    assert_eq!(back.w[2][31][7].to_bits(), m.w[2][31][7].to_bits());
}

#[test]
fn blob_errors() {
    let m = model(10);
    let good = blob(&m);
    let mut target = Box::new(M::zeroed());
    let mut load = |b: &[u8]| target.load_blob(b);

    assert_eq!(
        load(&good[..10]),
        Err(ModelError::Truncated {
            needed: HEADER_LEN,
            found: 10
        })
    );
    let mut bad = good.clone();
    bad[0] = b'X';
    assert_eq!(load(&bad), Err(ModelError::BadMagic));
    let mut bad = good.clone();
    bad[4] = 9;
    assert_eq!(load(&bad), Err(ModelError::UnsupportedVersion(9)));
    let mut bad = good.clone();
    bad[6] = 7;
    assert_eq!(load(&bad), Err(ModelError::UnsupportedFormat(7)));
    let mut bad = good.clone();
    bad[10] = 64;
    assert_eq!(
        load(&bad),
        Err(ModelError::DimsMismatch {
            expected: (5, 16, 32, 3),
            found: (5, 16, 64, 3)
        })
    );
    assert_eq!(
        load(&good[..good.len() - 1]),
        Err(ModelError::Truncated {
            needed: M::BLOB_LEN,
            found: M::BLOB_LEN - 1
        })
    );
    let mut long = good.clone();
    long.push(0);
    assert_eq!(
        load(&long),
        Err(ModelError::TrailingBytes {
            expected: M::BLOB_LEN,
            found: M::BLOB_LEN + 1
        })
    );
    let mut bad = good.clone();
    bad[100] ^= 1;
    assert!(matches!(load(&bad), Err(ModelError::Checksum { .. })));
    let mut bad = good.clone();
    bad[HEADER_LEN + 8..HEADER_LEN + 12].copy_from_slice(&f32::NAN.to_le_bytes());
    reseal(&mut bad);
    assert_eq!(load(&bad), Err(ModelError::NonFinite { index: 2 }));
    let mut small = [0u8; 8];
    assert_eq!(
        m.encode_blob(&mut small),
        Err(ModelError::BufferTooSmall {
            needed: M::BLOB_LEN
        })
    );
    // A failed load leaves the target untouched.
    assert!(target.w5.iter().all(|&v| v == 0.0));
}
