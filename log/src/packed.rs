//! Packed point records (Foxglove `PointCloud.data`, ROS `PointCloud2.data`): numeric field
//! types and the extraction of x, y, z at any offset and stride.

/// The numeric type of one packed field (both Foxglove's and ROS's codes map onto it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Numeric {
    /// Unsigned 8-bit integer.
    U8,
    /// Signed 8-bit integer.
    I8,
    /// Unsigned 16-bit integer.
    U16,
    /// Signed 16-bit integer.
    I16,
    /// Unsigned 32-bit integer.
    U32,
    /// Signed 32-bit integer.
    I32,
    /// IEEE 754 single.
    F32,
    /// IEEE 754 double.
    F64,
}

impl Numeric {
    /// From a `foxglove.NumericType` code (UINT8 1 .. FLOAT64 8).
    pub fn from_foxglove(code: u64) -> Option<Numeric> {
        Some(match code {
            1 => Numeric::U8,
            2 => Numeric::I8,
            3 => Numeric::U16,
            4 => Numeric::I16,
            5 => Numeric::U32,
            6 => Numeric::I32,
            7 => Numeric::F32,
            8 => Numeric::F64,
            _ => return None,
        })
    }

    /// From a `sensor_msgs/PointField` datatype code (INT8 1 .. FLOAT64 8).
    pub fn from_ros(code: u8) -> Option<Numeric> {
        Some(match code {
            1 => Numeric::I8,
            2 => Numeric::U8,
            3 => Numeric::I16,
            4 => Numeric::U16,
            5 => Numeric::I32,
            6 => Numeric::U32,
            7 => Numeric::F32,
            8 => Numeric::F64,
            _ => return None,
        })
    }

    /// The `sensor_msgs/PointField` datatype code.
    pub fn ros_code(self) -> u8 {
        match self {
            Numeric::I8 => 1,
            Numeric::U8 => 2,
            Numeric::I16 => 3,
            Numeric::U16 => 4,
            Numeric::I32 => 5,
            Numeric::U32 => 6,
            Numeric::F32 => 7,
            Numeric::F64 => 8,
        }
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            Numeric::U8 | Numeric::I8 => 1,
            Numeric::U16 | Numeric::I16 => 2,
            Numeric::U32 | Numeric::I32 | Numeric::F32 => 4,
            Numeric::F64 => 8,
        }
    }

    /// Reads one value from the start of `b` (which holds at least `size()` bytes).
    fn read(self, b: &[u8], big_endian: bool) -> Option<f64> {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b.get(..$n)?.try_into().ok()?;
                if big_endian {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }};
        }
        Some(match self {
            Numeric::U8 => f64::from(get!(u8, 1)),
            Numeric::I8 => f64::from(get!(i8, 1)),
            Numeric::U16 => f64::from(get!(u16, 2)),
            Numeric::I16 => f64::from(get!(i16, 2)),
            Numeric::U32 => f64::from(get!(u32, 4)),
            Numeric::I32 => f64::from(get!(i32, 4)),
            Numeric::F32 => f64::from(get!(f32, 4)),
            Numeric::F64 => get!(f64, 8),
        })
    }

    /// Writes `v` (rounded for integer types) in this type.
    pub fn write(self, v: f64, big_endian: bool, out: &mut Vec<u8>) {
        macro_rules! put {
            ($x:expr) => {{
                let x = $x;
                out.extend_from_slice(&if big_endian {
                    x.to_be_bytes()
                } else {
                    x.to_le_bytes()
                })
            }};
        }
        match self {
            Numeric::U8 => put!(v.round() as u8),
            Numeric::I8 => put!(v.round() as i8),
            Numeric::U16 => put!(v.round() as u16),
            Numeric::I16 => put!(v.round() as i16),
            Numeric::U32 => put!(v.round() as u32),
            Numeric::I32 => put!(v.round() as i32),
            Numeric::F32 => put!(v as f32),
            Numeric::F64 => put!(v),
        }
    }
}

/// Where one coordinate lives inside a point record.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Axis {
    pub offset: usize,
    pub ty: Numeric,
}

/// Extracts (x, y, z) of `count` records of `stride` bytes from `data` (missing axes read 0),
/// moved by `place` (the message's pose, or the identity), as the f32 the tracker takes.
/// Records whose coordinates are not finite (ROS's "no return" NaNs) are dropped; a finite
/// value that does not fit an f32 (1e39 in an f64 field, or a pose that moves a point that
/// far) is an error naming the point, never an infinite coordinate.
/// `record_at(i)` is the byte offset of record `i`, `None` when it overflows. Every offset
/// comes from the message, so all arithmetic is checked: a field offset near `u64::MAX` is an
/// error, not a wrap-around.
pub(crate) fn unpack(
    data: &[u8],
    count: usize,
    stride: usize,
    record_at: impl Fn(usize) -> Option<usize>,
    axes: &[Option<Axis>; 3],
    big_endian: bool,
    place: impl Fn([f64; 3]) -> [f64; 3],
) -> Result<Vec<[f32; 3]>, String> {
    for a in axes.iter().flatten() {
        if a.offset
            .checked_add(a.ty.size())
            .is_none_or(|end| end > stride)
        {
            return Err(format!(
                "field at offset {} ({} bytes) does not fit the point stride {stride}",
                a.offset,
                a.ty.size()
            ));
        }
    }
    let too_short = || {
        format!(
            "{count} points of {stride} bytes need more than the {} data bytes",
            data.len()
        )
    };
    if count > 0 {
        let end = record_at(count - 1).and_then(|s| s.checked_add(stride));
        if end.is_none_or(|e| e > data.len()) {
            return Err(too_short());
        }
    }
    // Every field fits a record and records lie in `data`, so `count` is bounded by the data.
    let mut out = Vec::with_capacity(count.min(data.len()));
    for i in 0..count {
        let rec = record_at(i)
            .and_then(|start| data.get(start..start.checked_add(stride)?))
            .ok_or_else(|| format!("point {i} lies outside the data"))?;
        let mut p = [0.0f64; 3];
        for (c, axis) in p.iter_mut().zip(axes) {
            if let Some(a) = axis {
                *c = rec
                    .get(a.offset..)
                    .and_then(|b| a.ty.read(b, big_endian))
                    .ok_or_else(|| format!("point {i} is cut short"))?;
            }
        }
        if !p.iter().all(|c| c.is_finite()) {
            continue;
        }
        let q = place(p);
        let f = q.map(|c| c as f32);
        if let Some(k) = f.iter().position(|c| !c.is_finite()) {
            return Err(format!(
                "point {i}: {} = {:e} is beyond the range of f32",
                ["x", "y", "z"][k],
                q[k]
            ));
        }
        out.push(f);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_offset_near_the_top_of_the_range_is_an_error() {
        let data = [0u8; 24];
        for offset in [usize::MAX, usize::MAX - 2, usize::MAX - 3] {
            let axes = [
                Some(Axis {
                    offset,
                    ty: Numeric::F32,
                }),
                Some(Axis {
                    offset: 4,
                    ty: Numeric::F32,
                }),
                None,
            ];
            let err = unpack(&data, 2, 12, |i| Some(i * 12), &axes, false, |p| p).unwrap_err();
            assert!(err.contains("does not fit the point stride"), "{err}");
        }
    }

    #[test]
    fn a_record_offset_that_overflows_is_an_error() {
        let data = [0u8; 24];
        let axes = [
            Some(Axis {
                offset: 0,
                ty: Numeric::F32,
            }),
            Some(Axis {
                offset: 4,
                ty: Numeric::F32,
            }),
            None,
        ];
        let err = unpack(
            &data,
            2,
            12,
            |i| (usize::MAX - 4).checked_add(i),
            &axes,
            false,
            |p| p,
        )
        .unwrap_err();
        assert!(err.contains("need more than"), "{err}");
        let pts = unpack(&data, 2, 12, |i| Some(i * 12), &axes, false, |p| p).unwrap();
        assert_eq!(pts, vec![[0.0; 3]; 2]);
    }
}
