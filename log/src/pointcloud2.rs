//! ROS 2 `sensor_msgs/msg/PointCloud2` in CDR (the layout of `docs/formats.md`): decoding for
//! real recordings and encoding for tests and tools.

use super::cloud_json::{CloudError, DecodedCloud};
use super::error::LogError;
use super::packed::{unpack, Axis, Numeric};

/// Schema name of ROS 2 point clouds.
pub const POINT_CLOUD2_NAME: &str = "sensor_msgs/msg/PointCloud2";

/// `ros2msg` schema text of `sensor_msgs/msg/PointCloud2` with its dependencies, in the
/// concatenated form ROS 2 bag writers store.
pub const POINT_CLOUD2_SCHEMA: &str = "\
std_msgs/Header header
uint32 height
uint32 width
PointField[] fields
bool is_bigendian
uint32 point_step
uint32 row_step
uint8[] data
bool is_dense
================================================================================
MSG: sensor_msgs/PointField
uint8 INT8 = 1
uint8 UINT8 = 2
uint8 INT16 = 3
uint8 UINT16 = 4
uint8 INT32 = 5
uint8 UINT32 = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8
string name
uint32 offset
uint8 datatype
uint32 count
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// One `sensor_msgs/PointField` of an encoded cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Pc2Field {
    /// Field name; x, y and z get the point's coordinates, any other field a filler value.
    pub name: String,
    /// Byte offset inside the point record.
    pub offset: u32,
    /// Its type.
    pub ty: Numeric,
}

/// How [`encode_pointcloud2`] lays out a cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Pc2Layout {
    /// The fields, in the order they are listed in the message (need not be offset order).
    pub fields: Vec<Pc2Field>,
    /// Bytes per point (>= the end of every field).
    pub point_step: u32,
    /// The point data's byte order (`is_bigendian`).
    pub data_big_endian: bool,
    /// The CDR encapsulation's byte order (`00 00` big, `00 01` little endian).
    pub cdr_big_endian: bool,
}

impl Pc2Layout {
    /// The usual layout: FLOAT32 x, y, z at 0, 4, 8, little endian throughout.
    pub fn xyz_f32() -> Pc2Layout {
        let f = |name: &str, offset| Pc2Field {
            name: name.into(),
            offset,
            ty: Numeric::F32,
        };
        Pc2Layout {
            fields: vec![f("x", 0), f("y", 4), f("z", 8)],
            point_step: 12,
            data_big_endian: false,
            cdr_big_endian: false,
        }
    }
}

/// CDR writer: alignment counts from the end of the 4-byte encapsulation header.
struct CdrOut {
    buf: Vec<u8>,
    be: bool,
}

impl CdrOut {
    fn align(&mut self, n: usize) {
        let pad = (n - (self.buf.len() - 4) % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        let b = if self.be {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        };
        self.buf.extend_from_slice(&b);
    }
    fn i32(&mut self, v: i32) {
        self.u32(v as u32);
    }
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
}

/// Encodes `points` as a CDR `sensor_msgs/msg/PointCloud2` (height 1, dense). Fields other
/// than x, y, z carry the point's index (so a reader that mixes them up gets wrong points).
/// Fails when a field does not fit inside `point_step`.
pub fn encode_pointcloud2(
    time_ns: u64,
    frame_id: &str,
    points: &[[f32; 3]],
    layout: &Pc2Layout,
) -> Result<Vec<u8>, LogError> {
    for f in &layout.fields {
        if f.offset as usize + f.ty.size() > layout.point_step as usize {
            return Err(LogError::BadLayout(format!(
                "field {} at offset {} does not fit point_step {}",
                f.name, f.offset, layout.point_step
            )));
        }
    }
    let step = layout.point_step as usize;
    let mut data = vec![0u8; step * points.len()];
    let mut tmp = Vec::with_capacity(8);
    for (i, p) in points.iter().enumerate() {
        for f in &layout.fields {
            let v = match f.name.as_str() {
                "x" => f64::from(p[0]),
                "y" => f64::from(p[1]),
                "z" => f64::from(p[2]),
                _ => (i % 100) as f64,
            };
            tmp.clear();
            f.ty.write(v, layout.data_big_endian, &mut tmp);
            let at = i * step + f.offset as usize;
            data[at..at + tmp.len()].copy_from_slice(&tmp);
        }
    }
    let mut w = CdrOut {
        buf: vec![0, if layout.cdr_big_endian { 0 } else { 1 }, 0, 0],
        be: layout.cdr_big_endian,
    };
    w.i32((time_ns / 1_000_000_000) as i32);
    w.u32((time_ns % 1_000_000_000) as u32);
    w.string(frame_id);
    w.u32(1);
    w.u32(points.len() as u32);
    w.u32(layout.fields.len() as u32);
    for f in &layout.fields {
        w.string(&f.name);
        w.u32(f.offset);
        w.u8(f.ty.ros_code());
        w.u32(1);
    }
    w.u8(u8::from(layout.data_big_endian));
    w.u32(layout.point_step);
    w.u32(layout.point_step * points.len() as u32);
    w.u32(data.len() as u32);
    w.buf.extend_from_slice(&data);
    w.u8(1);
    Ok(w.buf)
}

/// CDR reader over one message.
struct CdrIn<'a> {
    buf: &'a [u8],
    pos: usize,
    be: bool,
}

impl<'a> CdrIn<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let s = self
            .buf
            .get(self.pos..self.pos.saturating_add(n))
            .ok_or_else(|| format!("CDR message ends inside {what}"))?;
        self.pos += n;
        Ok(s)
    }
    fn align(&mut self, n: usize) {
        let rel = self.pos - 4;
        self.pos += (n - rel % n) % n;
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.align(4);
        let b: [u8; 4] = self
            .take(4, what)?
            .try_into()
            .map_err(|_| what.to_string())?;
        Ok(if self.be {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }
    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }
    fn string(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?;
        // The length counts the terminating NUL; tolerate writers that omit it.
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(b.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    }
}

/// Decodes one CDR `sensor_msgs/msg/PointCloud2`; x, y, z of any PointField type at any
/// offset, other fields ignored, both byte orders (CDR and data).
pub(crate) fn decode_pointcloud2(msg: &[u8]) -> Result<DecodedCloud, CloudError> {
    let head = msg
        .get(..4)
        .ok_or_else(|| "CDR message shorter than its 4-byte header".to_string())?;
    let be = match head[1] {
        0 | 2 => true,
        1 | 3 => false,
        k => return Err(CloudError::Bad(format!("unknown CDR encapsulation {k}"))),
    };
    let mut r = CdrIn {
        buf: msg,
        pos: 4,
        be,
    };
    r.u32("header.stamp.sec")?;
    r.u32("header.stamp.nanosec")?;
    let frame_id = r.string("header.frame_id")?;
    let height = r.u32("height")? as usize;
    let width = r.u32("width")? as usize;
    let n_fields = r.u32("fields")?;
    let mut axes: [Option<Axis>; 3] = [None, None, None];
    let mut bad_type: Option<(String, u8)> = None;
    for _ in 0..n_fields {
        let name = r.string("field name")?;
        let offset = r.u32("field offset")? as usize;
        let datatype = r.u8("field datatype")?;
        let count = r.u32("field count")?;
        let slot = match name.as_str() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => continue,
        };
        if count == 0 {
            return Err(CloudError::Bad(format!(
                "point field {name} has count 0 (it holds no value)"
            )));
        }
        match Numeric::from_ros(datatype) {
            Some(ty) => axes[slot] = Some(Axis { offset, ty }),
            None => bad_type = Some((name, datatype)),
        }
    }
    if let Some((name, code)) = bad_type {
        return Err(CloudError::FieldType(
            name,
            format!("{code} (PointField datatype)"),
        ));
    }
    let data_be = r.u8("is_bigendian")? != 0;
    let point_step = r.u32("point_step")? as usize;
    let row_step = r.u32("row_step")? as usize;
    let len = r.u32("data")? as usize;
    let data = r.take(len, "data")?;
    if axes.iter().filter(|a| a.is_some()).count() < 2 {
        return Err(CloudError::Bad(
            "fewer than two of the coordinate fields x, y, z".into(),
        ));
    }
    if width > 0 && row_step < width.saturating_mul(point_step) {
        return Err(CloudError::Bad(format!(
            "row_step {row_step} is shorter than width {width} x point_step {point_step}"
        )));
    }
    let count = height
        .checked_mul(width)
        .ok_or_else(|| "height x width overflows".to_string())?;
    // The rows must cover the data exactly: points beyond height x width would be silently
    // left out, and a short buffer means a broken message.
    let expected = if count == 0 {
        Some(0)
    } else {
        height.checked_mul(row_step)
    };
    if expected != Some(data.len()) {
        return Err(CloudError::Bad(format!(
            "data has {} bytes but height {height} x row_step {row_step} ({width} points of {point_step} bytes a row) is {}",
            data.len(),
            expected.map_or("more than fits in memory".to_string(), |e| e.to_string())
        )));
    }
    let w = width.max(1);
    let points = unpack(
        data,
        count,
        point_step,
        |i| {
            (i / w)
                .checked_mul(row_step)?
                .checked_add((i % w).checked_mul(point_step)?)
        },
        &axes,
        data_be,
        |p| p,
    )?;
    Ok(DecodedCloud { frame_id, points })
}
