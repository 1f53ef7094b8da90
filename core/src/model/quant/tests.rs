//! Quantised-decoder tests: the fixed-point helpers against gemmlowp's definitions and hand
//! values, the kernels and the whole integer pass against the i64 references bit for bit,
//! batch independence, accuracy against the f32 model, and one test per blob error.

use super::fixed::{rdbpot, requant_clamp, srdhm, Requant};
use super::kernels::{dot_block, matvec_block, requant_block, Dot, Matvec, Requantise};
use super::reference::{
    dot_ref, matvec_ref, point_ref, rdbpot_ref, requant_ref, srdhm_ref, MAX_ACC,
};
use super::*;
use crate::model::{Mlp, ModelError, SdfDecoder, SdfGrad, BLOCK, FORMAT_F32, HEADER_LEN};
use crate::rng::SplitMix64;
use std::boxed::Box;
use std::vec;
use std::vec::Vec;

const L: usize = 16;
const H: usize = 32;
type M = Mlp<L, H>;
type Q = QMlp<L, H>;

/// gemmlowp's test values: +-(1 << i) + {-2..2}, the ends of i32, and 1000 LCG values.
fn edge_values() -> Vec<i32> {
    let mut v = Vec::new();
    for i in 0..31 {
        for d in -2i64..=2 {
            for s in [1i64, -1] {
                let x = s * (1i64 << i) + d;
                if let Ok(x) = i32::try_from(x) {
                    v.push(x);
                }
            }
        }
    }
    v.extend([
        i32::MIN,
        i32::MIN + 1,
        i32::MIN + 2,
        i32::MAX,
        i32::MAX - 1,
        i32::MAX - 2,
    ]);
    let mut r: u32 = 1;
    for _ in 0..1000 {
        r = r.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        v.push(r as i32);
    }
    v
}

#[test]
fn srdhm_hand_values() {
    assert_eq!(srdhm(i32::MIN, i32::MIN), i32::MAX);
    assert_eq!(srdhm(1 << 30, 1 << 30), 1 << 29); // 0.5 * 0.5
    assert_eq!(srdhm(1, 1 << 30), 1); // 0.5 rounds up
    assert_eq!(srdhm(-1, 1 << 30), 0); // -0.5 rounds up (toward +infinity)
    assert_eq!(srdhm(-3, 1 << 30), -1); // -1.5 -> -1
    assert_eq!(srdhm(i32::MAX, i32::MAX), 2_147_483_646);
    assert_eq!(srdhm(i32::MIN, i32::MAX), -2_147_483_647);
    assert_eq!(srdhm(i32::MIN, 1 << 30), -(1 << 30));
    assert_eq!(srdhm(0, i32::MIN), 0);
}

#[test]
fn rdbpot_hand_values() {
    assert_eq!(rdbpot(-3, 1), -2);
    assert_eq!(rdbpot(3, 1), 2);
    assert_eq!(rdbpot(5, 1), 3);
    assert_eq!(rdbpot(-5, 1), -3);
    assert_eq!(rdbpot(-1, 1), -1);
    assert_eq!(rdbpot(-2, 2), -1); // -0.5 away from zero
    assert_eq!(rdbpot(-1, 2), 0); // -0.25
    assert_eq!(rdbpot(6, 2), 2); // 1.5
    assert_eq!(rdbpot(7, 0), 7);
    assert_eq!(rdbpot(i32::MIN, 31), -1);
    assert_eq!(rdbpot(i32::MAX, 31), 1);
    assert_eq!(rdbpot(1 << 30, 31), 1);
    assert_eq!(rdbpot(-(1 << 30), 31), -1);
    assert_eq!(rdbpot((1 << 30) - 1, 31), 0);
}

#[test]
fn srdhm_matches_gemmlowp_definition_over_edge_values() {
    let v = edge_values();
    for &a in &v {
        for &b in &v {
            assert_eq!(srdhm(a, b), srdhm_ref(a, b), "srdhm({a}, {b})");
        }
    }
}

#[test]
fn rdbpot_matches_definition_over_edge_values() {
    for &x in &edge_values() {
        for e in 0..=31 {
            assert_eq!(rdbpot(x, e), rdbpot_ref(x, e), "rdbpot({x}, {e})");
        }
    }
}

#[test]
fn requant_from_real_is_accurate() {
    let mut rng = SplitMix64::new(7);
    for k in 0..2000 {
        // Log-uniform over [2^-40, 1).
        let m = libm::exp2(-40.0 * f64::from(rng.next_f32())).min(0.999_999);
        let r = Requant::from_real(m);
        assert!((0..=31).contains(&r.shift));
        assert!(r.multiplier >= 0);
        if m >= libm::exp2(-32.0) {
            assert!(r.multiplier >= 1 << 30, "{m}: {r:?}");
            assert!(((r.to_real() - m) / m).abs() <= 1e-9, "{m}: {r:?}");
        }
        // Applied to an accumulator: within one unit of the exact product.
        let x = (rng.next_u64() as i32) >> (k % 31);
        let exact = f64::from(x) * m;
        assert!(
            (f64::from(r.apply(x)) - exact).abs() <= 1.0 + exact.abs() * 1e-8,
            "{x} * {m}"
        );
    }
    assert_eq!(Requant::from_real(0.0), Requant::default());
    assert_eq!(Requant::from_real(f64::NAN), Requant::default());
    assert_eq!(
        Requant::from_real(0.5),
        Requant {
            multiplier: 1 << 30,
            shift: 0
        }
    );
    assert_eq!(
        Requant::from_real(0.25),
        Requant {
            multiplier: 1 << 30,
            shift: 1
        }
    );
    let near_one = Requant::from_real(1.0);
    assert_eq!(near_one.shift, 0);
    assert_eq!(near_one.multiplier, i32::MAX);
}

#[test]
fn requant_matches_reference_over_edge_values() {
    let v = edge_values();
    let mut rng = SplitMix64::new(9);
    for _ in 0..200 {
        let r = Requant {
            multiplier: (rng.next_u64() as u32 >> 1) as i32,
            shift: rng.below(32) as u8,
        };
        for &x in &v {
            for qmax in [127i16, i16::MAX] {
                assert_eq!(
                    requant_clamp(x, r, qmax),
                    requant_ref(i64::from(x), r, qmax)
                );
            }
        }
    }
}

fn random_i8(rng: &mut SplitMix64) -> i8 {
    (rng.below(255) as i32 - 127) as i8
}

fn random_layer<const N: usize, const K: usize>(
    rng: &mut SplitMix64,
    extreme: bool,
) -> (Box<[[i8; K]; N]>, [i32; K]) {
    let mut w = Box::new([[0i8; K]; N]);
    for row in w.iter_mut() {
        for v in row.iter_mut() {
            *v = if extreme {
                if rng.below(2) == 0 {
                    127
                } else {
                    -127
                }
            } else {
                random_i8(rng)
            };
        }
    }
    let mut b = [0i32; K];
    for v in b.iter_mut() {
        *v = if extreme {
            BIAS_MAX
        } else {
            rng.below(1 << 31) as i32 - (1 << 30)
        };
    }
    (w, b)
}

fn random_x<const N: usize>(rng: &mut SplitMix64, extreme: bool, qmax: i16) -> [[i16; N]; BLOCK] {
    let mut x = [[0i16; N]; BLOCK];
    for xp in x.iter_mut() {
        for v in xp.iter_mut() {
            let q = u32::from(qmax.unsigned_abs());
            *v = if extreme {
                qmax
            } else {
                (rng.below(2 * q + 1) as i32 - q as i32) as i16
            };
            // A third of the inputs zero, as after a ReLU.
            if !extreme && rng.below(3) == 0 {
                *v = 0;
            }
        }
    }
    x
}

fn check_matvec<const N: usize>(rng: &mut SplitMix64, extreme: bool) {
    let (w, b) = random_layer::<N, H>(rng, extreme);
    let qmax = if rng.below(2) == 0 { 127 } else { i16::MAX };
    let x = random_x::<N>(rng, extreme, qmax);
    let n = 1 + rng.below(BLOCK as u32) as usize;
    let mut acc = [[0i32; H]; BLOCK];
    matvec_block(Matvec::new(&w, &b, &x, n, &mut acc));
    let mut req = [Requant::default(); H];
    for r in req.iter_mut() {
        *r = Requant::from_real(libm::exp2(-30.0 * f64::from(rng.next_f32())) * 0.999);
    }
    let mut y = [[0i16; H]; BLOCK];
    requant_block(Requantise::new(&acc, &req, qmax, None, n, &mut y));
    let wv: Vec<Vec<i8>> = w.iter().map(|r| r.to_vec()).collect();
    for p in 0..n {
        let r = matvec_ref(&wv, &b, &x[p]);
        for j in 0..H {
            assert!(r[j].abs() < i64::from(i32::MAX), "bound broken: {}", r[j]);
            assert_eq!(i64::from(acc[p][j]), r[j]);
            assert_eq!(y[p][j], requant_ref(r[j], req[j], qmax));
        }
    }
    // The transposed product of the backward pass, on the same weights.
    let mut g = [[0i16; H]; BLOCK];
    for gp in g.iter_mut() {
        for v in gp.iter_mut() {
            *v = if extreme {
                i16::MAX
            } else {
                rng.below(65535) as i32 as i16
            };
        }
    }
    let mut out = [[0i32; N]; BLOCK];
    dot_block(Dot::new(&w, &g, n, &mut out));
    for p in 0..n {
        let r = dot_ref(&wv, &g[p]);
        for i in 0..N {
            assert_eq!(i64::from(out[p][i]), r[i]);
        }
    }
}

#[test]
fn kernels_match_reference_on_random_layers() {
    let mut rng = SplitMix64::new(11);
    for k in 0..60 {
        let extreme = k % 10 == 0;
        check_matvec::<3>(&mut rng, extreme);
        check_matvec::<H>(&mut rng, extreme);
    }
}

#[test]
fn accumulators_reach_near_the_proven_bound_without_overflow() {
    // All inputs at +32767, all weights +127 and biases at +2^30, at fan-in 258.
    const N: usize = MAX_FAN_IN;
    let w = Box::new([[127i8; 4]; N]);
    let x = [[i16::MAX; N]; BLOCK];
    let mut acc = [[0i32; 4]; BLOCK];
    let bias = [BIAS_MAX; 4];
    matvec_block(Matvec::new(&w, &bias, &x, BLOCK, &mut acc));
    let exact = i64::from(BIAS_MAX) + N as i64 * 127 * 32767;
    assert!(exact < i64::from(i32::MAX));
    assert_eq!(i64::from(acc[0][0]), exact);
    assert!((N as i64 + 1) * 127 * 32767 + i64::from(BIAS_MAX) > i64::from(i32::MAX));
}

fn model(seed: u64) -> Box<M> {
    let mut m = Box::new(M::zeroed());
    m.fill_random(seed);
    m
}

fn codes(rng: &mut SplitMix64, n: usize) -> Vec<[f32; L]> {
    (0..n)
        .map(|_| {
            let mut z = [0.0f32; L];
            z.iter_mut().for_each(|v| *v = 0.3 * rng.normal());
            z
        })
        .collect()
}

fn points(rng: &mut SplitMix64, n: usize, r: f32) -> Vec<[f32; 3]> {
    (0..n)
        .map(|_| {
            let mut p = [0.0f32; 3];
            p.iter_mut().for_each(|v| *v = rng.uniform(-r, r));
            p
        })
        .collect()
}

fn quantized(m: &M, bits: ActBits, seed: u64) -> Box<Q> {
    let mut rng = SplitMix64::new(seed);
    let scales = WeightScales::of(m);
    let mut r = Ranges::default();
    for z in codes(&mut rng, 8) {
        let cb = m.code_bias(&z);
        for p in points(&mut rng, 64, 0.6) {
            r = r.max(Ranges::of_point(m, &scales, &cb, &p));
        }
    }
    let mut q = Box::new(Q::zeroed());
    q.quantize_into(m, &r, bits);
    q
}

#[test]
fn integer_pass_matches_reference_bit_for_bit() {
    for bits in [ActBits::Int16, ActBits::Int8] {
        let m = model(3);
        let q = quantized(&m, bits, 4);
        let mut rng = SplitMix64::new(5);
        let mut scratch = QScratch::new();
        MAX_ACC.store(0, std::sync::atomic::Ordering::Relaxed);
        for z in codes(&mut rng, 4) {
            let cb = q.code_bias(&z);
            let pts = points(&mut rng, 21, 0.7);
            let mut out = vec![
                SdfGrad {
                    sdf: 0.0,
                    dp: [0.0; 3]
                };
                pts.len()
            ];
            let mut dz = vec![[0.0f32; L]; pts.len()];
            q.backward_with(
                &Portable,
                DzPath::Integer,
                &mut scratch,
                &cb,
                &pts,
                &mut out,
                Some(&mut dz),
            );
            let mut dzf = vec![[0.0f32; L]; pts.len()];
            q.backward_with(
                &Portable,
                DzPath::Dequantised,
                &mut scratch,
                &cb,
                &pts,
                &mut out,
                Some(&mut dzf),
            );
            let mut vals = vec![0.0f32; pts.len()];
            q.eval(&cb, &pts, &mut vals);
            for (i, &p) in pts.iter().enumerate() {
                let (f, _, dp, dzr, dzfr) = point_ref(&q, &cb, p);
                assert_eq!(
                    dzfr.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    dzf[i].map(f32::to_bits).to_vec()
                );
                assert_eq!(f.to_bits(), out[i].sdf.to_bits());
                assert_eq!(f.to_bits(), vals[i].to_bits());
                assert_eq!(dp.map(f32::to_bits), out[i].dp.map(f32::to_bits));
                assert_eq!(dzr, dz[i].to_vec());
            }
        }
        // The witness: accumulators grew well past i16 but stayed inside the bound.
        let max = MAX_ACC.load(std::sync::atomic::Ordering::Relaxed);
        assert!(max > 1 << 16 && max < i64::from(i32::MAX), "{max}");
    }
}

#[test]
fn results_do_not_depend_on_batch_size() {
    let m = model(6);
    let q = quantized(&m, ActBits::Int16, 7);
    let mut rng = SplitMix64::new(8);
    let z = codes(&mut rng, 1)[0];
    let cb = q.code_bias(&z);
    let pts = points(&mut rng, 29, 0.6);
    let mut scratch = QScratch::new();
    for path in [DzPath::Integer, DzPath::Dequantised] {
        let mut all = vec![
            SdfGrad {
                sdf: 0.0,
                dp: [0.0; 3]
            };
            pts.len()
        ];
        let mut all_dz = vec![[0.0f32; L]; pts.len()];
        q.backward_with(
            &Portable,
            path,
            &mut scratch,
            &cb,
            &pts,
            &mut all,
            Some(&mut all_dz),
        );
        for chunk in [1usize, 3, 7, 8, 13] {
            for (k, c) in pts.chunks(chunk).enumerate() {
                let mut o = vec![
                    SdfGrad {
                        sdf: 0.0,
                        dp: [0.0; 3]
                    };
                    c.len()
                ];
                let mut d = vec![[0.0f32; L]; c.len()];
                q.backward_with(&Portable, path, &mut scratch, &cb, c, &mut o, Some(&mut d));
                for i in 0..c.len() {
                    let g = k * chunk + i;
                    assert_eq!(o[i].sdf.to_bits(), all[g].sdf.to_bits());
                    assert_eq!(o[i].dp.map(f32::to_bits), all[g].dp.map(f32::to_bits));
                    assert_eq!(d[i].map(f32::to_bits), all_dz[g].map(f32::to_bits));
                }
            }
        }
    }
}

/// (max |df|, mean |df|, mean |d dp|) against the f32 model, and its max |f| and |dp|.
///
/// Gradient errors are judged by their mean: where a ReLU switches between the two models
/// (a unit's pre-activation within quantisation error of 0) the piecewise-constant gradient
/// jumps, so its maximum error is large at a few points whatever the number format.
fn errors(m: &M, q: &Q, seed: u64) -> (f32, f32, f32, f32, f32) {
    let mut rng = SplitMix64::new(seed);
    let mut scratch = QScratch::new();
    let mut fs = crate::model::Scratch::new();
    let (mut maxf, mut sumf, mut maxg, mut fmax, mut gmax) =
        (0.0f32, 0.0f32, 0.0f32, 0.0f32, 0.0f32);
    let mut n = 0;
    for z in codes(&mut rng, 4) {
        let cb = m.code_bias(&z);
        let qcb = q.code_bias(&z);
        for p in points(&mut rng, 100, 0.5) {
            let r = m.sdf_grad(&cb, p, None, &mut fs);
            let mut o = [SdfGrad {
                sdf: 0.0,
                dp: [0.0; 3],
            }];
            q.eval_grad(&qcb, &[p], &mut o, None, &mut scratch);
            let e = (o[0].sdf - r.sdf).abs();
            maxf = maxf.max(e);
            sumf += e;
            fmax = fmax.max(r.sdf.abs());
            for d in 0..3 {
                maxg += (o[0].dp[d] - r.dp[d]).abs() / 3.0;
                gmax = gmax.max(r.dp[d].abs());
            }
            n += 1;
        }
    }
    (maxf, sumf / n as f32, maxg / n as f32, fmax, gmax)
}

#[test]
fn int16_model_tracks_the_f32_model() {
    let m = model(12);
    let q = quantized(&m, ActBits::Int16, 13);
    let (maxf, meanf, maxg, fmax, gmax) = errors(&m, &q, 14);
    std::println!("int16: max {maxf} mean {meanf} grad {maxg} of f {fmax} g {gmax}");
    assert!(fmax > 0.05 && gmax > 0.05, "degenerate test model");
    assert!(maxf < 0.03 * fmax, "sdf error {maxf} of {fmax}");
    assert!(maxg < 0.03 * gmax, "gradient error {maxg} of {gmax}");
    // And int8 activations are coarser but still follow the model.
    let q8 = quantized(&m, ActBits::Int8, 13);
    let (maxf8, meanf8, maxg8, _, _) = errors(&m, &q8, 14);
    std::println!("int8: max {maxf8} mean {meanf8} grad {maxg8}");
    assert!(maxf8 > maxf && maxf8 < 0.2 * fmax, "{maxf8} vs {maxf}");
}

#[test]
fn dz_paths_agree_with_the_f32_model() {
    let m = model(15);
    let q = quantized(&m, ActBits::Int16, 16);
    let mut rng = SplitMix64::new(17);
    let mut scratch = QScratch::new();
    let mut fs = crate::model::Scratch::new();
    let z = codes(&mut rng, 1)[0];
    let (cb, qcb) = (m.code_bias(&z), q.code_bias(&z));
    let mut dmax = 0.0f32;
    let mut err = [0.0f32; 2];
    let n = 50;
    for p in points(&mut rng, n, 0.5) {
        let mut dzr = [0.0f32; L];
        m.sdf_grad(&cb, p, Some(&mut dzr), &mut fs);
        for (e, path) in err.iter_mut().zip([DzPath::Integer, DzPath::Dequantised]) {
            let mut o = [SdfGrad {
                sdf: 0.0,
                dp: [0.0; 3],
            }];
            let mut d = [[0.0f32; L]];
            q.backward_with(
                &Portable,
                path,
                &mut scratch,
                &qcb,
                &[p],
                &mut o,
                Some(&mut d),
            );
            for k in 0..L {
                *e += (d[0][k] - dzr[k]).abs() / (L * n) as f32;
            }
        }
        dmax = dzr.iter().fold(dmax, |a, &v| a.max(v.abs()));
    }
    assert!(dmax > 0.01);
    assert!(
        err[0] < 0.03 * dmax && err[1] < 0.03 * dmax,
        "{err:?} of {dmax}"
    );
}

#[test]
fn decoder_trait_runs_the_quantised_model() {
    use crate::model::SdfDecoder;
    fn via<D: SdfDecoder<L>>(d: &D, p: [f32; 3]) -> (f32, SdfGrad) {
        let code = d.prepare(&d.mean_code());
        let mut v = [0.0f32];
        d.eval(&code, &[p], &mut v);
        let mut g = [SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        }];
        let mut s = D::new_scratch();
        d.eval_grad(&code, &[p], &mut g, None, &mut s);
        (v[0], g[0])
    }
    let m = model(18);
    let q = quantized(&m, ActBits::Int16, 19);
    let (vq, gq) = via(&*q, [0.1, -0.2, 0.3]);
    let (vf, _) = via(&*m, [0.1, -0.2, 0.3]);
    assert_eq!(vq.to_bits(), gq.sdf.to_bits());
    assert!((vq - vf).abs() < 0.01, "{vq} vs {vf}");
}

#[test]
fn quantisation_is_deterministic_and_zeroed_is_valid() {
    let m = model(20);
    let a = quantized(&m, ActBits::Int16, 21);
    let b = quantized(&m, ActBits::Int16, 21);
    assert_eq!(blob(&a), blob(&b));
    let z = Box::new(Q::zeroed());
    let mut back = Box::new(Q::zeroed());
    back.load_blob(&blob(&z)).unwrap();
    assert_eq!(z.sdf(&z.code_bias(&[0.3; L]), [0.1, 0.2, 0.3]), 0.0);
}

fn blob(q: &Q) -> Vec<u8> {
    let mut b = vec![0u8; Q::BLOB_LEN];
    assert_eq!(q.encode_blob(&mut b), Ok(Q::BLOB_LEN));
    b
}

fn reseal(b: &mut [u8]) {
    let n = b.len() - 4;
    let c = crate::crc32::crc32(&b[..n]);
    b[n..].copy_from_slice(&c.to_le_bytes());
}

const _: () = assert!(Q::BLOB_LEN * 2 < M::BLOB_LEN);
const _: () = assert!(crate::model::DefaultQMlp::BLOB_LEN * 3 < crate::model::DefaultMlp::BLOB_LEN);

#[test]
fn blob_round_trip() {
    let m = model(22);
    let q = quantized(&m, ActBits::Int16, 23);
    let b = blob(&q);
    assert_eq!(b[6], FORMAT_INT8);
    let mut back = Box::new(Q::zeroed());
    back.load_blob(&b).unwrap();
    assert_eq!(blob(&back), b);
    let z = [0.1f32; L];
    let p = [0.2, -0.1, 0.05];
    assert_eq!(
        q.sdf(&q.code_bias(&z), p).to_bits(),
        back.sdf(&back.code_bias(&z), p).to_bits()
    );
    // Smaller than the f32 blob even at these small dims, and 3x smaller at the default ones
    // (checked at compile time, below).
    assert_eq!(b.len(), Q::BLOB_LEN);
}

/// Offsets of payload fields (bytes after the header) for the error tests.
const OFF_QMAX: usize = HEADER_LEN;
const OFF_RESERVED: usize = HEADER_LEN + 2;
const OFF_IN_SCALE: usize = HEADER_LEN + 4;
const OFF_W1P: usize = HEADER_LEN + 8;
const OFF_REQ1_SHIFT: usize = OFF_W1P + 3 * H + 4 * H + 4 * H;
/// Index (in values) of the first layer-1 shift.
const IDX_REQ1_SHIFT: usize = 3 + 3 * H + H + H;

/// A model, its int8 blob, and the f32 model it came from.
fn fixture() -> (Box<M>, Box<Q>, Vec<u8>) {
    let m = model(24);
    let q = quantized(&m, ActBits::Int16, 25);
    let good = blob(&q);
    (m, q, good)
}

/// Loads into a fresh model, checking that nothing was written on failure.
fn load(b: &[u8]) -> Result<(), ModelError> {
    let mut t = Box::new(Q::zeroed());
    let r = t.load_blob(b);
    if r.is_err() {
        assert_eq!(blob(&t), blob(&Q::zeroed()));
    }
    r
}

/// The good blob with `bytes` written at `at`, resealed so it gets past the CRC.
fn patched(at: usize, bytes: &[u8]) -> Result<(), ModelError> {
    let (_, _, mut b) = fixture();
    b[at..at + bytes.len()].copy_from_slice(bytes);
    reseal(&mut b);
    load(&b)
}

#[test]
fn blob_error_truncated_header() {
    let (_, _, good) = fixture();
    assert_eq!(load(&good), Ok(()));
    assert_eq!(
        load(&good[..10]),
        Err(ModelError::Truncated {
            needed: HEADER_LEN,
            found: 10
        })
    );
}

#[test]
fn blob_error_bad_magic() {
    let (_, _, mut bad) = fixture();
    bad[0] = b'X';
    assert_eq!(load(&bad), Err(ModelError::BadMagic));
}

#[test]
fn blob_error_unsupported_version() {
    let (_, _, mut bad) = fixture();
    bad[4] = 9;
    assert_eq!(load(&bad), Err(ModelError::UnsupportedVersion(9)));
}

#[test]
fn blob_error_unsupported_format_both_ways() {
    let (m, _, good) = fixture();
    let mut f = vec![0u8; M::BLOB_LEN];
    m.encode_blob(&mut f).unwrap();
    assert_eq!(load(&f), Err(ModelError::UnsupportedFormat(FORMAT_F32)));
    assert_eq!(
        M::zeroed().load_blob(&good),
        Err(ModelError::UnsupportedFormat(FORMAT_INT8))
    );
}

#[test]
fn blob_error_dims_mismatch() {
    let (_, _, mut bad) = fixture();
    bad[8] = 17;
    assert_eq!(
        load(&bad),
        Err(ModelError::DimsMismatch {
            expected: (5, L as u16, H as u16, 3),
            found: (5, 17, H as u16, 3)
        })
    );
}

#[test]
fn blob_error_truncated_payload() {
    let (_, _, good) = fixture();
    assert_eq!(
        load(&good[..good.len() - 1]),
        Err(ModelError::Truncated {
            needed: Q::BLOB_LEN,
            found: Q::BLOB_LEN - 1
        })
    );
}

#[test]
fn blob_error_trailing_bytes() {
    let (_, _, mut long) = fixture();
    long.push(0);
    assert_eq!(
        load(&long),
        Err(ModelError::TrailingBytes {
            expected: Q::BLOB_LEN,
            found: Q::BLOB_LEN + 1
        })
    );
}

#[test]
fn blob_error_checksum() {
    let (_, _, mut bad) = fixture();
    bad[OFF_W1P] ^= 1;
    assert!(matches!(load(&bad), Err(ModelError::Checksum { .. })));
}

#[test]
fn blob_error_non_finite() {
    assert_eq!(
        patched(OFF_IN_SCALE, &f32::NAN.to_le_bytes()),
        Err(ModelError::NonFinite { index: 2 })
    );
    assert_eq!(
        patched(OFF_IN_SCALE, &f32::INFINITY.to_le_bytes()),
        Err(ModelError::NonFinite { index: 2 })
    );
}

#[test]
fn blob_error_out_of_range_scale_qmax_reserved() {
    assert_eq!(
        patched(OFF_IN_SCALE, &(-1.0f32).to_le_bytes()),
        Err(ModelError::OutOfRange { index: 2 })
    );
    assert_eq!(
        patched(OFF_IN_SCALE, &0.0f32.to_le_bytes()),
        Err(ModelError::OutOfRange { index: 2 })
    );
    assert_eq!(
        patched(OFF_QMAX, &100i16.to_le_bytes()),
        Err(ModelError::OutOfRange { index: 0 })
    );
    assert_eq!(
        patched(OFF_RESERVED, &[1, 0]),
        Err(ModelError::OutOfRange { index: 1 })
    );
}

#[test]
fn blob_error_out_of_range_weight_shift_multiplier() {
    // -128 would break the |w| <= 127 the overflow proof uses.
    assert_eq!(
        patched(OFF_W1P + 5, &[0x80]),
        Err(ModelError::OutOfRange { index: 3 + 5 })
    );
    assert_eq!(
        patched(OFF_REQ1_SHIFT + 2, &[32]),
        Err(ModelError::OutOfRange {
            index: IDX_REQ1_SHIFT + 2
        })
    );
    assert_eq!(
        patched(OFF_REQ1_SHIFT - 4 * H, &(-5i32).to_le_bytes()),
        Err(ModelError::OutOfRange {
            index: IDX_REQ1_SHIFT - H
        })
    );
}

#[test]
fn blob_error_out_of_range_bias_and_gradient_constant() {
    // Layer 2's first bias: after w1z, s1z, b1 and layer 2's weights and scales.
    let off_b2 = OFF_REQ1_SHIFT + H + L * H + 8 * H + H * H + 4 * H;
    let idx_b2 = IDX_REQ1_SHIFT + H + L * H + 2 * H + H * H + H;
    assert_eq!(
        patched(off_b2, &(BIAS_MAX + 1).to_le_bytes()),
        Err(ModelError::OutOfRange { index: idx_b2 })
    );
    assert_eq!(patched(off_b2, &(-BIAS_MAX).to_le_bytes()), Ok(()));
    // The int16 g_top values exceed qmax once qmax says int8.
    assert!(matches!(
        patched(OFF_QMAX, &127i16.to_le_bytes()),
        Err(ModelError::OutOfRange { .. })
    ));
}

#[test]
fn blob_error_buffer_too_small() {
    let (_, q, _) = fixture();
    let mut small = vec![0u8; Q::BLOB_LEN - 1];
    assert_eq!(
        q.encode_blob(&mut small),
        Err(ModelError::BufferTooSmall {
            needed: Q::BLOB_LEN
        })
    );
}

#[test]
fn blob_len_matches_the_walk() {
    let q = Box::new(Q::zeroed());
    let mut n = 0usize;
    let mut kinds = 0usize;
    q.walk(&mut |k, _| {
        n += k.size();
        kinds += 1;
    });
    assert_eq!(HEADER_LEN + n + 4, Q::BLOB_LEN);
    assert!(kinds > 3 * H * H);
}

/// Kernels that write a marker into every output of a transposed product that its caller
/// does not need ([`Dot::needed`]), as a kernel that skips those rows may leave anything.
/// It counts the outputs it overwrote.
#[derive(Default)]
struct Scribble(core::cell::Cell<usize>);

impl IntKernels for Scribble {
    fn dot_block<const N: usize, const H: usize>(&self, op: Dot<'_, N, H>) {
        let Dot {
            w,
            g,
            n,
            out,
            needed,
        } = op;
        dot_block(Dot::new(w, g, n, &mut *out));
        if let Some(m) = needed {
            for (o, mp) in out.iter_mut().zip(m.iter()).take(n) {
                for (v, &k) in o.iter_mut().zip(mp.iter()) {
                    if k <= 0 {
                        *v = 0x5A5A_5A5A;
                        self.0.set(self.0.get() + 1);
                    }
                }
            }
        }
    }
}

/// One backward pass into fresh scratch, gradients and df/dz.
type BackwardRun<'a> = dyn Fn(&mut QScratch<H>, &mut [SdfGrad], &mut [[f32; L]]) + 'a;

#[test]
fn outputs_a_product_does_not_need_are_not_read() {
    for bits in [ActBits::Int16, ActBits::Int8] {
        let m = model(11);
        let q = quantized(&m, bits, 12);
        let mut rng = SplitMix64::new(13);
        let z = codes(&mut rng, 1)[0];
        let cb = q.code_bias(&z);
        let pts = points(&mut rng, 27, 0.6);
        let grad = SdfGrad {
            sdf: 0.0,
            dp: [0.0; 3],
        };
        for path in [DzPath::Integer, DzPath::Dequantised] {
            let run = |k: &BackwardRun<'_>| {
                let (mut o, mut d) = (vec![grad; pts.len()], vec![[0.0f32; L]; pts.len()]);
                let mut s = QScratch::new();
                k(&mut s, &mut o, &mut d);
                let bits = o.iter().flat_map(|g| [g.sdf].into_iter().chain(g.dp));
                let bits: Vec<u32> = bits
                    .chain(d.iter().flatten().copied())
                    .map(f32::to_bits)
                    .collect();
                bits
            };
            let portable =
                run(&|s, o, d| q.backward_with(&Portable, path, s, &cb, &pts, o, Some(d)));
            let k = Scribble::default();
            let scribbled = run(&|s, o, d| q.backward_with(&k, path, s, &cb, &pts, o, Some(d)));
            assert_eq!(portable, scribbled, "{bits:?}, {path:?}");
            // The marker did land: some units are off for some points.
            assert!(k.0.get() > 100, "{} outputs overwritten", k.0.get());
        }
    }
}
