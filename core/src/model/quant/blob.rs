//! The int8 model blob: number format 1 in the common header (`model/blob.rs`).
//!
//! Same header, CRC and error discipline as the f32 blob. The payload, little endian, in
//! this order (`req` = `H` multipliers as i32, then `H` shifts as u8):
//! ```text
//! qmax i16 (127 or 32767), reserved u16 (0), in_scale f32
//! layer 1:    w1p i8 [3][H], s1p f32 [H], req1
//!             w1z i8 [L][H], s1z f32 [H], b1 f32 [H]
//! layers 2-4: w i8 [H][H], scales f32 [H], biases i32 [H], req
//! output:     w5 i8 [H], s5 f32, b5 i32
//! act_scale f32 [4], out_scale f32
//! grad_scale f32 [4], g_top i16 [H], bwd_req x 3, dz_scale f32, dz_req
//! mean code f32 [L]
//! ```
//! Checks run in the f32 blob's order (header, number format, dims, total length, CRC), then
//! every value: f32 values must be finite ([`ModelError::NonFinite`]), scales positive,
//! int8 weights in `+-127`, biases in `+-2^30`, multipliers `>= 0`, shifts `<= 31`, int16
//! values within `qmax`, qmax 127 or 32767, the reserved field 0 ([`ModelError::OutOfRange`]);
//! `index` counts values (not bytes) in payload order. `self` is written only after every
//! check passed.

use super::fixed::{Requant, MAX_SHIFT};
use super::qmlp::{QMlp, BIAS_MAX};
use crate::model::blob::{checked_payload, encode_frame, ModelError, HEADER_LEN};

/// Number-format byte of an int8 model.
pub const FORMAT_INT8: u8 = 1;

/// What a payload value is: its size and the check it must pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    Qmax,
    Reserved,
    I8,
    I16,
    Bias,
    Mult,
    Shift,
    Scale,
    F32,
}

impl Kind {
    pub(super) const fn size(self) -> usize {
        match self {
            Self::I8 | Self::Shift => 1,
            Self::Qmax | Self::Reserved | Self::I16 => 2,
            _ => 4,
        }
    }
}

/// Raw bits of a value as the walkers pass them (sign-extension is by kind).
pub(super) type Raw = u32;

fn i8s<'a>(f: &mut impl FnMut(Kind, Raw), v: impl Iterator<Item = &'a i8>) {
    v.for_each(|&x| f(Kind::I8, Raw::from(x as u8)));
}
fn f32s(f: &mut impl FnMut(Kind, Raw), kind: Kind, v: &[f32]) {
    v.iter().for_each(|&x| f(kind, x.to_bits()));
}
fn reqs(f: &mut impl FnMut(Kind, Raw), v: &[Requant]) {
    v.iter().for_each(|r| f(Kind::Mult, r.multiplier as u32));
    v.iter().for_each(|r| f(Kind::Shift, Raw::from(r.shift)));
}

fn set_i8s<'a>(g: &mut impl FnMut(Kind) -> Raw, v: impl Iterator<Item = &'a mut i8>) {
    v.for_each(|x| *x = g(Kind::I8) as u8 as i8);
}
fn set_f32s(g: &mut impl FnMut(Kind) -> Raw, kind: Kind, v: &mut [f32]) {
    v.iter_mut().for_each(|x| *x = f32::from_bits(g(kind)));
}
fn set_reqs(g: &mut impl FnMut(Kind) -> Raw, v: &mut [Requant]) {
    v.iter_mut()
        .for_each(|r| r.multiplier = g(Kind::Mult) as i32);
    v.iter_mut().for_each(|r| r.shift = g(Kind::Shift) as u8);
}

impl<const L: usize, const H: usize> QMlp<L, H> {
    /// Payload bytes of this model's int8 blob.
    const PAYLOAD_LEN: usize = 2
        + 2
        + 4
        + (3 * H + 4 * H + 5 * H)
        + (L * H + 4 * H + 4 * H)
        + 3 * (H * H + 4 * H + 4 * H + 5 * H)
        + (H + 4 + 4)
        + 16
        + 4
        + 16
        + 2 * H
        + 3 * 5 * H
        + 4
        + 5 * H
        + 4 * L;

    /// Size in bytes of this model's int8 blob.
    pub const BLOB_LEN: usize = HEADER_LEN + Self::PAYLOAD_LEN + 4;

    /// Every payload value in blob order.
    pub(super) fn walk(&self, f: &mut impl FnMut(Kind, Raw)) {
        f(Kind::Qmax, Raw::from(self.qmax as u16));
        f(Kind::Reserved, 0);
        f(Kind::Scale, self.in_scale.to_bits());
        i8s(f, self.w1p.iter().flatten());
        f32s(f, Kind::Scale, &self.s1p);
        reqs(f, &self.req1);
        i8s(f, self.w1z.iter().flatten());
        f32s(f, Kind::Scale, &self.s1z);
        f32s(f, Kind::F32, &self.b1);
        for (((w, s), b), r) in self.w.iter().zip(&self.sw).zip(&self.b).zip(&self.req) {
            i8s(f, w.iter().flatten());
            f32s(f, Kind::Scale, s);
            b.iter().for_each(|&x| f(Kind::Bias, x as u32));
            reqs(f, r);
        }
        i8s(f, self.w5.iter());
        f(Kind::Scale, self.s5.to_bits());
        f(Kind::Bias, self.b5 as u32);
        f32s(f, Kind::Scale, &self.act_scale);
        f(Kind::Scale, self.out_scale.to_bits());
        f32s(f, Kind::Scale, &self.grad_scale);
        self.g_top
            .iter()
            .for_each(|&x| f(Kind::I16, Raw::from(x as u16)));
        self.bwd_req.iter().for_each(|r| reqs(f, r));
        f(Kind::Scale, self.dz_scale.to_bits());
        reqs(f, &self.dz_req);
        f32s(f, Kind::F32, &self.mean_code);
    }

    /// Sets every payload value in blob order (the mirror of [`Self::walk`]).
    fn walk_mut(&mut self, g: &mut impl FnMut(Kind) -> Raw) {
        self.qmax = g(Kind::Qmax) as u16 as i16;
        let _reserved = g(Kind::Reserved);
        self.in_scale = f32::from_bits(g(Kind::Scale));
        set_i8s(g, self.w1p.iter_mut().flatten());
        set_f32s(g, Kind::Scale, &mut self.s1p);
        set_reqs(g, &mut self.req1);
        set_i8s(g, self.w1z.iter_mut().flatten());
        set_f32s(g, Kind::Scale, &mut self.s1z);
        set_f32s(g, Kind::F32, &mut self.b1);
        for (((w, s), b), r) in self
            .w
            .iter_mut()
            .zip(self.sw.iter_mut())
            .zip(self.b.iter_mut())
            .zip(self.req.iter_mut())
        {
            set_i8s(g, w.iter_mut().flatten());
            set_f32s(g, Kind::Scale, s);
            b.iter_mut().for_each(|x| *x = g(Kind::Bias) as i32);
            set_reqs(g, r);
        }
        set_i8s(g, self.w5.iter_mut());
        self.s5 = f32::from_bits(g(Kind::Scale));
        self.b5 = g(Kind::Bias) as i32;
        set_f32s(g, Kind::Scale, &mut self.act_scale);
        self.out_scale = f32::from_bits(g(Kind::Scale));
        set_f32s(g, Kind::Scale, &mut self.grad_scale);
        self.g_top
            .iter_mut()
            .for_each(|x| *x = g(Kind::I16) as u16 as i16);
        self.bwd_req.iter_mut().for_each(|r| set_reqs(g, r));
        self.dz_scale = f32::from_bits(g(Kind::Scale));
        set_reqs(g, &mut self.dz_req);
        set_f32s(g, Kind::F32, &mut self.mean_code);
    }

    /// Checks an int8 blob and, only if every check passes, loads it into `self` in place.
    pub fn load_blob(&mut self, bytes: &[u8]) -> Result<(), ModelError> {
        let payload = checked_payload(bytes, FORMAT_INT8, L, H, Self::BLOB_LEN)?;
        // Pass 1: check every value (the walk gives the kinds; `self` is not touched).
        let mut at = 0usize;
        let mut index = 0usize;
        let mut qmax = 0i32;
        let mut err: Option<ModelError> = None;
        self.walk(&mut |kind, _| {
            let raw = read(payload, &mut at, kind);
            if err.is_none() {
                err = check(kind, raw, &mut qmax, index);
            }
            index += 1;
        });
        if let Some(e) = err {
            return Err(e);
        }
        // Pass 2: write.
        let mut at = 0usize;
        self.walk_mut(&mut |kind| read(payload, &mut at, kind));
        Ok(())
    }

    /// Encodes the model as an int8 blob into `out`; returns the length written.
    pub fn encode_blob(&self, out: &mut [u8]) -> Result<usize, ModelError> {
        encode_frame(out, FORMAT_INT8, L, H, Self::BLOB_LEN, |body| {
            let mut at = 0usize;
            self.walk(&mut |kind, raw| {
                let n = kind.size();
                if let Some(dst) = body.get_mut(at..at + n) {
                    dst.copy_from_slice(raw.to_le_bytes().get(..n).unwrap_or(&[]));
                }
                at += n;
            });
        })
    }
}

/// Reads one value of `kind` at `*at` (zero past the end, which the length check excludes).
fn read(payload: &[u8], at: &mut usize, kind: Kind) -> Raw {
    let n = kind.size();
    let mut b = [0u8; 4];
    if let (Some(src), Some(dst)) = (payload.get(*at..*at + n), b.get_mut(..n)) {
        dst.copy_from_slice(src);
    }
    *at += n;
    Raw::from_le_bytes(b)
}

/// The range check of one value; `qmax` is set by the (first) Qmax value.
fn check(kind: Kind, raw: Raw, qmax: &mut i32, index: usize) -> Option<ModelError> {
    let out = Some(ModelError::OutOfRange { index });
    let ok = match kind {
        Kind::Qmax => {
            let q = i32::from(raw as u16 as i16);
            *qmax = q;
            q == 127 || q == i32::from(i16::MAX)
        }
        Kind::Reserved => raw == 0,
        Kind::I8 => raw as u8 as i8 != i8::MIN,
        Kind::I16 => i32::from(raw as u16 as i16).abs() <= *qmax,
        Kind::Bias => (raw as i32).unsigned_abs() <= BIAS_MAX.unsigned_abs(),
        Kind::Mult => raw as i32 >= 0,
        Kind::Shift => raw <= Raw::from(MAX_SHIFT),
        Kind::Scale | Kind::F32 => {
            let v = f32::from_bits(raw);
            if !v.is_finite() {
                return Some(ModelError::NonFinite { index });
            }
            kind == Kind::F32 || v > 0.0
        }
    };
    if ok {
        None
    } else {
        out
    }
}
