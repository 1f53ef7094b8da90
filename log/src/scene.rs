//! Boxes in `foxglove.SceneUpdate` JSON (each entity's first cube is its box) and the yaw
//! quaternions both ways.

use super::cloud_json::{field, num};
use super::types::TrackBox;
use sdftrack_core::geometry::{BoundingBox, Pose};
use serde_json::Value;

/// Quaternion (x, y, z, w) of a rotation by `yaw` about +z.
pub fn yaw_quaternion(yaw: f32) -> [f64; 4] {
    let half = f64::from(yaw) * 0.5;
    [0.0, 0.0, half.sin(), half.cos()]
}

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
            // A zero (or overflowing) quaternion is no rotation: it would read as yaw 0.
            let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
            if !(norm.is_finite() && norm > 1e-6) {
                return Err(format!(
                    "orientation ({}, {}, {}, {}) is not a rotation (its norm is {norm})",
                    q[0], q[1], q[2], q[3]
                ));
            }
            // Values are checked as the f32 the tracker gets: 1e39 is finite JSON, infinite f32.
            let value = |v: &serde_json::Value, key: &str, what: &str| -> Result<f32, String> {
                let x = num(v, key)? as f32;
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(format!(
                        "{what} {key} = {} is not a finite f32",
                        num(v, key)?
                    ))
                }
            };
            let size = field(cube, "size")?;
            let [l, w, h] = ["x", "y", "z"].map(|k| value(size, k, "size"));
            let (l, w, h) = (l?, w?, h?);
            for (k, v) in [("x", l), ("y", w), ("z", h)] {
                if v <= 0.0 {
                    return Err(format!("size {k} = {v} is not positive"));
                }
            }
            Ok(BoundingBox {
                pose: Pose {
                    x: value(p, "x", "position")?,
                    y: value(p, "y", "position")?,
                    z: value(p, "z", "position")?,
                    yaw: quaternion_yaw(q.map(|c| c / norm)) as f32,
                },
                l,
                w,
                h,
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn update(size: [f64; 3], q: [f64; 4], x: f64) -> Vec<u8> {
        serde_json::to_vec(&json!({"entities": [{"id": "car", "cubes": [{
            "pose": {"position": {"x": x, "y": 0.0, "z": 0.0},
                     "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}},
            "size": {"x": size[0], "y": size[1], "z": size[2]},
        }]}]}))
        .unwrap()
    }

    #[test]
    fn sound_boxes_decode_with_their_yaw() {
        let half = 0.25f64;
        let b = decode_scene_boxes(&update(
            [4.0, 2.0, 1.5],
            [0.0, 0.0, half.sin(), half.cos()],
            1.0,
        ))
        .unwrap();
        assert_eq!(b.len(), 1);
        assert!((b[0].bbox.pose.yaw - 0.5).abs() < 1e-6);
        // A quaternion that is not unit length is normalised, not rejected.
        let b = decode_scene_boxes(&update([4.0, 2.0, 1.5], [0.0, 0.0, 0.0, 2.0], 1.0)).unwrap();
        assert_eq!(b[0].bbox.pose.yaw, 0.0);
    }

    #[test]
    fn boxes_that_cannot_be_tracked_are_refused_by_entity() {
        let unit = [0.0, 0.0, 0.0, 1.0];
        for (bytes, says) in [
            (update([1e39, 2.0, 1.5], unit, 0.0), "not a finite f32"),
            (
                update([0.0, 2.0, 1.5], unit, 0.0),
                "size x = 0 is not positive",
            ),
            (
                update([4.0, -2.0, 1.5], unit, 0.0),
                "size y = -2 is not positive",
            ),
            (update([4.0, 2.0, 1.5], [0.0; 4], 0.0), "not a rotation"),
            (update([4.0, 2.0, 1.5], unit, 1e39), "position x"),
        ] {
            let err = decode_scene_boxes(&bytes).unwrap_err();
            assert!(err.contains("entity car") && err.contains(says), "{err}");
        }
    }
}
