//! The live inputs of a block for the int8 forward product: after a ReLU, about a third of
//! a hidden layer's units are off for all of a block's points on a tracked object, and their
//! products add nothing. Integer sums are exact, so leaving them out changes no bit.

use sdftrack_core::model::BLOCK;

/// The inputs of `x` nonzero for one of the first `n` points at least, ascending, two at a
/// time: `rows[k]` is the `k`-th pair's two input rows and `values[p][k]` point `p`'s two
/// inputs as the halves of one `i32` (the first in the low half). An odd last input pairs
/// with itself and a zero value. Returns the number of pairs.
#[inline(always)]
pub(super) fn live_pairs<const N: usize>(
    x: &[[i16; N]; BLOCK],
    n: usize,
    rows: &mut [(usize, usize); N],
    values: &mut [[i32; N]; BLOCK],
) -> usize {
    let mut any = [0i16; N];
    for xp in x.iter().take(n) {
        for (a, &v) in any.iter_mut().zip(xp.iter()) {
            *a |= v;
        }
    }
    let mut live = [0usize; N];
    let mut count = 0;
    for (i, &a) in any.iter().enumerate() {
        if let Some(slot) = live.get_mut(count) {
            *slot = i;
        }
        count += usize::from(a != 0);
    }
    let live = live.get(..count).unwrap_or(&[]);
    let mut pairs = 0;
    for (slot, two) in rows.iter_mut().zip(live.chunks(2)) {
        let (i0, i1) = match *two {
            [i0, i1] => (i0, Some(i1)),
            [i0] => (i0, None),
            _ => break,
        };
        *slot = (i0, i1.unwrap_or(i0));
        for (vp, xp) in values.iter_mut().zip(x.iter()).take(n) {
            let lo = xp.get(i0).copied().unwrap_or(0);
            let hi = i1.and_then(|i| xp.get(i)).copied().unwrap_or(0);
            if let Some(v) = vp.get_mut(pairs) {
                *v = (u32::from(lo as u16) | (u32::from(hi as u16) << 16)) as i32;
            }
        }
        pairs += 1;
    }
    pairs
}
