//! Shrinking a failing input for a regression test (`cargo xtask fuzz --minimize`).

use base64::Engine;
use serde_json::Value;

/// Pre-order node count.
fn count(v: &Value) -> usize {
    1 + match v {
        Value::Array(a) => a.iter().map(count).sum(),
        Value::Object(o) => o.values().map(count).sum(),
        _ => 0,
    }
}

/// Removes the `k`-th node (pre-order; the root cannot be removed); true when it did.
fn remove_nth(v: &mut Value, k: &mut usize) -> bool {
    match v {
        Value::Array(a) => {
            for i in 0..a.len() {
                if *k == 1 {
                    a.remove(i);
                    return true;
                }
                *k -= 1;
                if remove_nth(&mut a[i], k) {
                    return true;
                }
            }
            false
        }
        Value::Object(o) => {
            let keys: Vec<String> = o.keys().cloned().collect();
            for key in keys {
                if *k == 1 {
                    o.remove(&key);
                    return true;
                }
                *k -= 1;
                if let Some(x) = o.get_mut(&key) {
                    if remove_nth(x, k) {
                        return true;
                    }
                }
            }
            false
        }
        _ => false,
    }
}

/// Shortens the base64 `data` strings of `v` (decoded, byte ranges removed, re-encoded).
fn shrink_data(v: &mut Value, fails: &dyn Fn(&Value) -> bool) {
    let Some(Value::String(s)) = v.get("data").cloned() else {
        return;
    };
    let engine = base64::engine::general_purpose::STANDARD;
    let Ok(raw) = engine.decode(s.as_bytes()) else {
        return;
    };
    let test = |b: &[u8]| {
        let mut c = v.clone();
        c["data"] = Value::String(engine.encode(b));
        fails(&c)
    };
    let raw = bytes(raw, &test);
    v["data"] = Value::String(engine.encode(&raw));
}

/// Removes members and elements while `fails` holds, until nothing more can go.
pub fn json(mut v: Value, fails: &dyn Fn(&Value) -> bool) -> Value {
    loop {
        let mut changed = false;
        let mut k = 1;
        while k < count(&v) {
            let mut c = v.clone();
            let mut idx = k;
            if remove_nth(&mut c, &mut idx) && fails(&c) {
                v = c;
                changed = true;
            } else {
                k += 1;
            }
        }
        shrink_data(&mut v, fails);
        if !changed {
            return v;
        }
    }
}

/// Delta debugging over bytes: removes ranges of halving size while `fails` holds.
pub fn bytes(mut best: Vec<u8>, fails: &dyn Fn(&[u8]) -> bool) -> Vec<u8> {
    let mut chunk = best.len() / 2;
    while chunk >= 1 {
        let mut at = 0;
        let mut shrunk = false;
        while at < best.len() {
            let end = (at + chunk).min(best.len());
            let mut cand = best[..at].to_vec();
            cand.extend_from_slice(&best[end..]);
            if fails(&cand) {
                best = cand;
                shrunk = true;
            } else {
                at += chunk;
            }
        }
        if !shrunk {
            chunk /= 2;
        }
    }
    best
}
