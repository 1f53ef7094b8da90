//! Quantisation tests. The numbers behind the design choices (errors of each quantisation
//! choice against the f32 model, kernel speed) are printed by a report program, not a test:
//! `cargo run --release -p sdftrack --example quantize_report`.

use super::*;
use sdftrack_core::model::{DefaultQMlp, SdfDecoder};

type M = Mlp<16, 32>;

fn model(seed: u64) -> Box<M> {
    let mut m = Box::new(M::zeroed());
    m.fill_random(seed);
    m
}

#[test]
fn bad_inputs_are_refused_with_clear_errors() {
    let m = model(1);
    let pts = cube_points(10, 0.5, 2);
    let codes = calibration_codes(&*m, 2, 0.3, 3);
    let o = QuantizeOptions::default();
    let err = |r: Result<Box<QMlp<16, 32>>, QuantizeError>| r.err().unwrap();
    assert_eq!(
        err(quantize(&*m, &[], &codes, &o)),
        QuantizeError::Empty { what: "points" }
    );
    assert_eq!(
        err(quantize(&*m, &pts, &[], &o)),
        QuantizeError::Empty { what: "codes" }
    );
    let mut bad = pts.clone();
    bad[4][1] = f32::NAN;
    let e = err(quantize(&*m, &bad, &codes, &o));
    assert_eq!(
        e,
        QuantizeError::NonFinite {
            what: "point",
            index: 4
        }
    );
    assert_eq!(
        e.to_string(),
        "calibration point 4 has a non-finite coordinate"
    );
    let mut badz = codes.clone();
    badz[1][0] = f32::INFINITY;
    assert_eq!(
        err(quantize(&*m, &pts, &badz, &o)),
        QuantizeError::NonFinite {
            what: "code",
            index: 1
        }
    );
    let p = QuantizeOptions {
        percentile: 0.0,
        ..o
    };
    assert!(matches!(
        err(quantize(&*m, &pts, &codes, &p)),
        QuantizeError::BadOption {
            name: "percentile",
            ..
        }
    ));
    let h = QuantizeOptions { headroom: 0.5, ..o };
    assert!(matches!(
        err(quantize(&*m, &pts, &codes, &h)),
        QuantizeError::BadOption {
            name: "headroom",
            ..
        }
    ));
}

#[test]
fn percentiles_clip_below_the_maximum() {
    let m = model(4);
    let pts = cube_points(500, 0.5, 5);
    let codes = calibration_codes(&*m, 3, 0.3, 6);
    let max = calibrate(&*m, &pts, &codes, 1.0).unwrap();
    let p90 = calibrate(&*m, &pts, &codes, 0.9).unwrap();
    assert_eq!(max.input, p90.input);
    for l in 0..4 {
        assert!(
            p90.act[l] < max.act[l] && p90.act[l] > 0.0,
            "{l}: {p90:?} {max:?}"
        );
        assert!(p90.grad[l] <= max.grad[l] && p90.grad[l] > 0.0);
    }
    let mut v = vec![3.0, 1.0, 2.0, 4.0];
    assert_eq!(percentile_of(&mut v, 0.5), 2.0);
    assert_eq!(percentile_of(&mut v, 1.0), 4.0);
    assert_eq!(percentile_of(&mut v, 0.01), 1.0);
}

#[test]
fn quantized_model_is_deterministic_and_tracks_the_f32_model() {
    let m = model(7);
    let pts = cube_points(400, 0.5, 8);
    let codes = calibration_codes(&*m, 4, 0.3, 9);
    let o = QuantizeOptions::default();
    let a = quantize(&*m, &pts, &codes, &o).unwrap();
    let b = quantize(&*m, &pts, &codes, &o).unwrap();
    let blob = |q: &QMlp<16, 32>| {
        let mut v = vec![0u8; QMlp::<16, 32>::BLOB_LEN];
        q.encode_blob(&mut v).unwrap();
        v
    };
    assert_eq!(blob(&a), blob(&b));
    let held = cube_points(300, 0.5, 10);
    let z = calibration_codes(&*m, 1, 0.3, 11)[1];
    let (cb, qcb) = (m.code_bias(&z), a.code_bias(&z));
    let mut worst = 0.0f32;
    let mut range = 0.0f32;
    for p in held {
        let f = m.sdf(&cb, p);
        worst = worst.max((a.sdf(&qcb, p) - f).abs());
        range = range.max(f.abs());
    }
    assert!(range > 0.05 && worst < 0.03 * range, "{worst} of {range}");
}

/// The shipped int8 model is the standard quantisation of the shipped f32 model, bit for bit
/// (so `sdftrack quantize --output core/models/default_int8.sdfm` reproduces it), and GPTQ
/// rounding actually changed weights against round to nearest.
#[test]
fn shipped_int8_model_is_the_standard_quantisation() {
    let m = crate::model_io::load_default();
    let q = quantize_standard(&*m).unwrap();
    let mut blob = vec![0u8; DefaultQMlp::BLOB_LEN];
    let n = q.encode_blob(&mut blob).unwrap();
    assert_eq!(
        &blob[..n],
        crate::model_io::DEFAULT_QMODEL,
        "core/models/default_int8.sdfm is stale: rewrite it with `sdftrack quantize --output core/models/default_int8.sdfm`"
    );
    let shipped = crate::model_io::load_default_qmodel();
    let near = quantize_standard_with(
        &*m,
        &QuantizeOptions {
            rounding: WeightRounding::Nearest,
            ..QuantizeOptions::default()
        },
    )
    .unwrap();
    let mut near_blob = vec![0u8; DefaultQMlp::BLOB_LEN];
    near.encode_blob(&mut near_blob).unwrap();
    assert_ne!(near_blob[..n], blob[..n]);
    // Same scales and ranges: the two differ in weights only, so they agree closely.
    let z = m.mean_code;
    let (cs, cn) = (shipped.code_bias(&z), near.code_bias(&z));
    for p in [[0.1f32, -0.05, 0.02], [0.3, 0.1, -0.1], [-0.2, 0.0, 0.15]] {
        let (a, b) = (shipped.sdf(&cs, p), near.sdf(&cn, p));
        assert!((a - b).abs() < 0.02, "{p:?}: {a} vs {b}");
    }
}

/// The shipped int8 device model is the standard quantisation of the shipped f32 device model
/// (`sdftrack quantize --model core/models/device.sdfm --output core/models/device_int8.sdfm`
/// reproduces it).
#[test]
fn shipped_device_model_is_the_standard_quantisation() {
    let m = crate::model_io::load_device_model();
    let q = quantize_standard(&*m).unwrap();
    let mut blob = vec![0u8; sdftrack_core::model::DeviceQMlp::BLOB_LEN];
    let n = q.encode_blob(&mut blob).unwrap();
    assert_eq!(
        &blob[..n],
        crate::model_io::DEVICE_QMODEL,
        "core/models/device_int8.sdfm is stale: rewrite it with `sdftrack quantize --model core/models/device.sdfm --output core/models/device_int8.sdfm`"
    );
}
