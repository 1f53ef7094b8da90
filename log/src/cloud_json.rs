//! Decoding `foxglove.PointCloud` JSON messages: any field order, NumericType 1..8, any
//! stride, with the message's pose applied.

use super::packed::{unpack, Axis, Numeric};
use base64::Engine;
use serde_json::Value;

/// A decoded cloud: its frame and the points in that frame.
#[derive(Debug)]
pub(crate) struct DecodedCloud {
    pub frame_id: String,
    pub points: Vec<[f32; 3]>,
}

/// Why a cloud could not be decoded.
#[derive(Debug)]
pub(crate) enum CloudError {
    /// x, y or z has a type we cannot read: (field, type as stated).
    FieldType(String, String),
    /// Anything else, as one line.
    Bad(String),
}

impl From<String> for CloudError {
    fn from(s: String) -> Self {
        CloudError::Bad(s)
    }
}

pub(crate) fn field<'a>(v: &'a Value, key: &str) -> Result<&'a Value, String> {
    v.get(key).ok_or_else(|| format!("missing field {key}"))
}

pub(crate) fn num(v: &Value, key: &str) -> Result<f64, String> {
    field(v, key)?
        .as_f64()
        .ok_or_else(|| format!("field {key} is not a number"))
}

/// A rigid transform: unit quaternion (x, y, z, w) and translation.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Transform {
    pub q: [f64; 4],
    pub t: [f64; 3],
}

impl Transform {
    /// Reads a `foxglove.Pose` (position + orientation); the quaternion is normalised.
    pub fn from_pose_json(pose: &Value) -> Result<Transform, String> {
        let p = field(pose, "position")?;
        let o = field(pose, "orientation")?;
        let t = [num(p, "x")?, num(p, "y")?, num(p, "z")?];
        let q = [num(o, "x")?, num(o, "y")?, num(o, "z")?, num(o, "w")?];
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(n.is_finite() && n > 0.0) {
            return Err("pose orientation is not a rotation (zero quaternion)".into());
        }
        Ok(Transform {
            q: q.map(|c| c / n),
            t,
        })
    }

    /// R(q) p + t.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.q;
        let [px, py, pz] = p;
        // v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z).
        let cx = y * pz - z * py;
        let cy = z * px - x * pz;
        let cz = x * py - y * px;
        let ccx = y * cz - z * cy;
        let ccy = z * cx - x * cz;
        let ccz = x * cy - y * cx;
        [
            px + 2.0 * (w * cx + ccx) + self.t[0],
            py + 2.0 * (w * cy + ccy) + self.t[1],
            pz + 2.0 * (w * cz + ccz) + self.t[2],
        ]
    }
}

/// Decodes one `foxglove.PointCloud` JSON message.
pub(crate) fn decode_point_cloud_json(data: &[u8]) -> Result<DecodedCloud, CloudError> {
    let v: Value = serde_json::from_slice(data).map_err(|e| format!("invalid JSON: {e}"))?;
    let frame_id = field(&v, "frame_id")?
        .as_str()
        .ok_or_else(|| "frame_id is not a string".to_string())?
        .to_string();
    let transform = match v.get("pose") {
        Some(p) => Some(Transform::from_pose_json(p)?),
        None => None,
    };
    let stride = field(&v, "point_stride")?
        .as_u64()
        .ok_or_else(|| "point_stride is not a non-negative integer".to_string())?
        as usize;
    let fields = field(&v, "fields")?
        .as_array()
        .ok_or_else(|| "fields is not an array".to_string())?;
    let mut axes: [Option<Axis>; 3] = [None, None, None];
    for f in fields {
        let name = field(f, "name")?.as_str().unwrap_or("");
        let slot = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => continue,
        };
        let ty_v = field(f, "type")?;
        let ty = ty_v
            .as_u64()
            .and_then(Numeric::from_foxglove)
            .ok_or_else(|| {
                CloudError::FieldType(name.to_string(), format!("{ty_v} (NumericType)"))
            })?;
        let offset = field(f, "offset")?
            .as_u64()
            .ok_or_else(|| format!("offset of field {name} is not a non-negative integer"))?
            as usize;
        axes[slot] = Some(Axis { offset, ty });
    }
    if axes.iter().filter(|a| a.is_some()).count() < 2 {
        return Err(CloudError::Bad(
            "fewer than two of the coordinate fields x, y, z".into(),
        ));
    }
    let b64 = field(&v, "data")?
        .as_str()
        .ok_or_else(|| "data is not a string".to_string())?;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .map_err(|e| format!("data is not base64: {e}"))?;
    let count = if stride == 0 {
        if !bytes.is_empty() {
            return Err(CloudError::Bad("point_stride 0 with non-empty data".into()));
        }
        0
    } else {
        if bytes.len() % stride != 0 {
            return Err(CloudError::Bad(format!(
                "data length {} is not a multiple of point_stride {stride}",
                bytes.len()
            )));
        }
        bytes.len() / stride
    };
    let points = unpack(
        &bytes,
        count,
        stride,
        |i| i.checked_mul(stride),
        &axes,
        false,
        |p| match &transform {
            Some(t) => t.apply(p),
            None => p,
        },
    )?;
    Ok(DecodedCloud { frame_id, points })
}
