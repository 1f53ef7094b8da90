//! Decoding boxes from `foxglove.SceneUpdate` JSON: each entity's first cube is its box.

use super::cloud_json::{field, num};
use super::types::TrackBox;
use sdftrack_core::geometry::{BoundingBox, Pose};
use serde_json::Value;

/// Yaw (rotation about +z) of a unit quaternion (x, y, z, w).
pub fn quaternion_yaw(q: [f64; 4]) -> f64 {
    let [x, y, z, w] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The boxes of one SceneUpdate (entities without cubes are skipped).
pub(crate) fn decode_scene_boxes(data: &[u8]) -> Result<Vec<TrackBox>, String> {
    let v: Value = serde_json::from_slice(data).map_err(|e| format!("invalid JSON: {e}"))?;
    let entities = field(&v, "entities")?
        .as_array()
        .ok_or_else(|| "entities is not an array".to_string())?;
    let mut out = Vec::new();
    for (i, e) in entities.iter().enumerate() {
        let Some(cube) = e
            .get("cubes")
            .and_then(Value::as_array)
            .and_then(|c| c.first())
        else {
            continue;
        };
        let id = field(e, "id")
            .and_then(|v| v.as_str().ok_or_else(|| "id is not a string".into()))
            .map_err(|m| format!("entity {i}: {m}"))?;
        let parse = || -> Result<BoundingBox, String> {
            let pose = field(cube, "pose")?;
            let p = field(pose, "position")?;
            let o = field(pose, "orientation")?;
            let q = [num(o, "x")?, num(o, "y")?, num(o, "z")?, num(o, "w")?];
            let size = field(cube, "size")?;
            Ok(BoundingBox {
                pose: Pose {
                    x: num(p, "x")? as f32,
                    y: num(p, "y")? as f32,
                    z: num(p, "z")? as f32,
                    yaw: quaternion_yaw(q) as f32,
                },
                l: num(size, "x")? as f32,
                w: num(size, "y")? as f32,
                h: num(size, "z")? as f32,
            })
        };
        let bbox = parse().map_err(|m| format!("entity {id}: cube {m}"))?;
        out.push(TrackBox {
            track_id: id.to_string(),
            bbox,
        });
    }
    Ok(out)
}

/// Whether a SceneUpdate carries at least one cube (cheap test for channel choice).
pub(crate) fn has_cubes(data: &[u8]) -> bool {
    serde_json::from_slice::<Value>(data)
        .ok()
        .and_then(|v| {
            v.get("entities").and_then(Value::as_array).map(|es| {
                es.iter().any(|e| {
                    e.get("cubes")
                        .and_then(Value::as_array)
                        .is_some_and(|c| !c.is_empty())
                })
            })
        })
        .unwrap_or(false)
}
