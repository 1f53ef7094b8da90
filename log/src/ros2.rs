//! ROS 2 output for RViz2 users: `visualization_msgs/msg/MarkerArray` (boxes as CUBE markers,
//! shapes as TRIANGLE_LIST markers) and `tf2_msgs/msg/TFMessage` (each tracked object's frame),
//! encoded as CDR (little endian, XCDR1 alignment: every primitive aligned to its size,
//! counted from the end of the 4-byte encapsulation header) with their `ros2msg` schemas in
//! the concatenated form rosbag2 stores.
//!
//! `Marker` gained fields after Humble (texture, UV coordinates, an embedded mesh file); the
//! CDR layout differs, so the distribution is chosen ([`Ros2Distro`]) and the schema matches
//! the bytes.

use sdftrack_core::geometry::Pose;

/// Schema name of marker arrays.
pub const MARKER_ARRAY_NAME: &str = "visualization_msgs/msg/MarkerArray";
/// Schema name of transform messages.
pub const TF_MESSAGE_NAME: &str = "tf2_msgs/msg/TFMessage";

/// Which ROS 2 distribution's `visualization_msgs/msg/Marker` layout to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Ros2Distro {
    /// Humble (and Foxy, Galactic): no texture or mesh-file fields.
    Humble,
    /// Jazzy (and Iron, Kilted, Rolling): texture, UV coordinates and mesh file appended.
    #[default]
    Jazzy,
}

impl Ros2Distro {
    /// Its name ("humble", "jazzy").
    pub fn name(self) -> &'static str {
        match self {
            Ros2Distro::Humble => "humble",
            Ros2Distro::Jazzy => "jazzy",
        }
    }
}

const SEPARATOR: &str =
    "================================================================================\n";

const MARKER_HEAD: &str = "\
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12
int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
";

const MARKER_TAIL_HUMBLE: &str = "\
string text
string mesh_resource
bool mesh_use_embedded_materials
";

const MARKER_TAIL_JAZZY: &str = "\
string texture_resource
sensor_msgs/CompressedImage texture
UVCoordinate[] uv_coordinates
string text
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
";

/// One dependency's definition: its `MSG:` line, then a line per field.
macro_rules! msg {
    ($name:literal: $($field:literal),+) => {
        concat!("MSG: ", $name, "\n", $($field, "\n"),+)
    };
}
const HEADER: &str = msg!("std_msgs/Header": "builtin_interfaces/Time stamp", "string frame_id");
const TIME: &str = msg!("builtin_interfaces/Time": "int32 sec", "uint32 nanosec");
const DURATION: &str = msg!("builtin_interfaces/Duration": "int32 sec", "uint32 nanosec");
const POSE: &str = msg!("geometry_msgs/Pose": "Point position", "Quaternion orientation");
const POINT: &str = msg!("geometry_msgs/Point": "float64 x", "float64 y", "float64 z");
const QUATERNION: &str =
    msg!("geometry_msgs/Quaternion": "float64 x 0", "float64 y 0", "float64 z 0", "float64 w 1");
const VECTOR3: &str = msg!("geometry_msgs/Vector3": "float64 x", "float64 y", "float64 z");
const COLOR: &str = msg!("std_msgs/ColorRGBA": "float32 r", "float32 g", "float32 b", "float32 a");
const COMPRESSED_IMAGE: &str =
    msg!("sensor_msgs/CompressedImage": "std_msgs/Header header", "string format", "uint8[] data");
const TRANSFORM_STAMPED: &str = msg!("geometry_msgs/TransformStamped":
    "std_msgs/Header header", "string child_frame_id", "Transform transform");
const TRANSFORM: &str =
    msg!("geometry_msgs/Transform": "Vector3 translation", "Quaternion rotation");
const UV: &str = msg!("visualization_msgs/UVCoordinate": "float32 u", "float32 v");
const MESH_FILE: &str = msg!("visualization_msgs/MeshFile": "string filename", "uint8[] data");

fn concatenated(main: &str, deps: &[&str]) -> String {
    let mut s = main.to_string();
    for d in deps {
        s.push_str(SEPARATOR);
        s.push_str(d);
    }
    s
}

/// `ros2msg` schema text of `visualization_msgs/msg/MarkerArray` for `distro`.
pub fn marker_array_schema(distro: Ros2Distro) -> String {
    let mut marker = format!("MSG: visualization_msgs/Marker\n{MARKER_HEAD}");
    let mut deps = vec![
        HEADER, TIME, POSE, POINT, QUATERNION, VECTOR3, COLOR, DURATION,
    ];
    match distro {
        Ros2Distro::Humble => marker.push_str(MARKER_TAIL_HUMBLE),
        Ros2Distro::Jazzy => {
            marker.push_str(MARKER_TAIL_JAZZY);
            deps.extend([COMPRESSED_IMAGE, UV, MESH_FILE]);
        }
    }
    let mut all = vec![marker.as_str()];
    all.extend(deps);
    concatenated("visualization_msgs/Marker[] markers\n", &all)
}

/// `ros2msg` schema text of `tf2_msgs/msg/TFMessage`.
pub fn tf_message_schema() -> String {
    concatenated(
        "geometry_msgs/TransformStamped[] transforms\n",
        &[
            TRANSFORM_STAMPED,
            HEADER,
            TIME,
            TRANSFORM,
            VECTOR3,
            QUATERNION,
        ],
    )
}

/// What a [`Marker`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerKind {
    /// A box: `pose` is its centre and yaw, `scale` its size (l, w, h).
    Cube,
    /// Triangles: three `points` each, placed by `pose` (scale 1).
    TriangleList,
    /// Removes the marker with this `ns` and `id`.
    Delete,
}

/// One marker of a [`encode_marker_array`] message.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker<'a> {
    /// Frame of `pose`.
    pub frame_id: &'a str,
    /// Namespace (with `id`, the marker's name in RViz2).
    pub ns: &'a str,
    /// Id within the namespace.
    pub id: i32,
    /// What it draws.
    pub kind: MarkerKind,
    /// Where.
    pub pose: Pose,
    /// Size (cubes) or (1, 1, 1).
    pub scale: [f64; 3],
    /// RGBA in 0..1.
    pub color: [f32; 4],
    /// Re-transformed into its frame at every time step (for markers in a moving frame).
    pub frame_locked: bool,
    /// Triangle corners (TRIANGLE_LIST), three per triangle.
    pub points: &'a [[f32; 3]],
}

/// Little-endian CDR writer; alignment counts from the end of the encapsulation header.
struct Cdr(Vec<u8>);

impl Cdr {
    fn new() -> Cdr {
        Cdr(vec![0x00, 0x01, 0x00, 0x00])
    }
    fn align(&mut self, n: usize) {
        let pad = (n - (self.0.len() - 4) % n) % n;
        self.0.resize(self.0.len() + pad, 0);
    }
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    /// A primitive's little-endian bytes, aligned to its size.
    fn primitive<const N: usize>(&mut self, bytes: [u8; N]) {
        self.align(N);
        self.0.extend_from_slice(&bytes);
    }
    fn u32(&mut self, v: u32) {
        self.primitive(v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.primitive(v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.primitive(v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.primitive(v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    /// A sequence length (u32; saturates, which no message here comes near).
    fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }
    fn time(&mut self, time_ns: u64) {
        let sec = i32::try_from(time_ns / 1_000_000_000).unwrap_or(i32::MAX);
        self.i32(sec);
        self.u32((time_ns % 1_000_000_000) as u32);
    }
    fn header(&mut self, time_ns: u64, frame_id: &str) {
        self.time(time_ns);
        self.string(frame_id);
    }
    /// A fixed-size run of float64 fields (a point, a vector, a quaternion).
    fn vector<const N: usize>(&mut self, v: [f64; N]) {
        for c in v {
            self.f64(c);
        }
    }
    fn yaw_quaternion(&mut self, yaw: f32) {
        self.vector(super::scene::yaw_quaternion(yaw));
    }
}

/// Encodes a `visualization_msgs/msg/MarkerArray` in `distro`'s layout, every marker stamped
/// `time_ns`, lifetime 0 (until replaced or deleted).
pub fn encode_marker_array(time_ns: u64, markers: &[Marker<'_>], distro: Ros2Distro) -> Vec<u8> {
    let mut c = Cdr::new();
    c.len(markers.len());
    for m in markers {
        c.header(time_ns, m.frame_id);
        c.string(m.ns);
        c.i32(m.id);
        let (ty, action) = match m.kind {
            MarkerKind::Cube => (1, 0),
            MarkerKind::TriangleList => (11, 0),
            MarkerKind::Delete => (1, 2),
        };
        c.i32(ty);
        c.i32(action);
        c.vector([m.pose.x, m.pose.y, m.pose.z].map(f64::from));
        c.yaw_quaternion(m.pose.yaw);
        c.vector(m.scale);
        for v in m.color {
            c.f32(v);
        }
        // lifetime
        c.i32(0);
        c.u32(0);
        c.u8(u8::from(m.frame_locked));
        c.len(m.points.len());
        for p in m.points {
            c.vector(p.map(f64::from));
        }
        // colors
        c.len(0);
        if distro == Ros2Distro::Jazzy {
            // texture_resource, texture (header, format, data), uv_coordinates
            c.string("");
            c.header(0, "");
            c.string("");
            c.len(0);
            c.len(0);
        }
        // text, mesh_resource
        c.string("");
        c.string("");
        if distro == Ros2Distro::Jazzy {
            // mesh_file (filename, data)
            c.string("");
            c.len(0);
        }
        c.u8(0);
    }
    c.0
}

/// One transform of a [`encode_tf_message`]: `child`'s pose in `parent`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transform<'a> {
    /// The parent frame.
    pub parent: &'a str,
    /// The child frame.
    pub child: &'a str,
    /// The child frame's origin and yaw in the parent frame.
    pub pose: Pose,
}

/// Encodes a `tf2_msgs/msg/TFMessage`, every transform stamped `time_ns`.
pub fn encode_tf_message(time_ns: u64, transforms: &[Transform<'_>]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.len(transforms.len());
    for t in transforms {
        c.header(time_ns, t.parent);
        c.string(t.child);
        c.vector([t.pose.x, t.pose.y, t.pose.z].map(f64::from));
        c.yaw_quaternion(t.pose.yaw);
    }
    c.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn u32_at(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
    }

    #[test]
    fn a_transform_message_has_the_cdr_layout() {
        let b = encode_tf_message(
            3_000_000_007,
            &[Transform {
                parent: "world",
                child: "sdftrack/7",
                pose: Pose::new(1.0, 2.0, 3.0, 0.0),
            }],
        );
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(u32_at(&b, 4), 1, "one transform");
        assert_eq!(u32_at(&b, 8), 3, "sec");
        assert_eq!(u32_at(&b, 12), 7, "nanosec");
        assert_eq!(u32_at(&b, 16), 6, "\"world\" and its NUL");
        assert_eq!(&b[20..26], b"world\0");
        // "sdftrack/7": length at 28 (aligned from 26), 11 bytes to 43; the first f64 is
        // aligned to 8 counted from the encapsulation's end: offset 44 (40 past the header).
        assert_eq!(u32_at(&b, 28), 11);
        assert_eq!(&b[32..43], b"sdftrack/7\0");
        assert_eq!(&b[43..44], &[0], "padding");
        assert_eq!(f64::from_le_bytes(b[44..52].try_into().unwrap()), 1.0);
        let w = f64::from_le_bytes(b[b.len() - 8..].try_into().unwrap());
        assert_eq!(w, 1.0, "identity rotation's w last");
        assert_eq!(b.len(), 44 + 7 * 8);
    }

    #[test]
    fn jazzy_markers_are_humble_markers_plus_the_newer_fields() {
        let tri = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let m = Marker {
            frame_id: "world",
            ns: "sdftrack/shape",
            id: 0,
            kind: MarkerKind::TriangleList,
            pose: Pose::default(),
            scale: [1.0; 3],
            color: [1.0, 0.5, 0.25, 1.0],
            frame_locked: true,
            points: &tri,
        };
        let h = encode_marker_array(5, std::slice::from_ref(&m), Ros2Distro::Humble);
        let j = encode_marker_array(5, std::slice::from_ref(&m), Ros2Distro::Jazzy);
        assert!(j.len() > h.len());
        // Identical up to the end of the colors sequence; Humble's tail after it is text
        // (4 + 1), padding (3), mesh_resource (4 + 1) and a bool: 14 bytes.
        let same = h.iter().zip(&j).take_while(|(a, b)| a == b).count();
        assert!(same >= h.len() - 14, "{same} of {}", h.len());
        // The three corners are there as f64.
        let corner = 1.0f64.to_le_bytes();
        assert!(h.windows(8).any(|w| w == corner));
        assert!(marker_array_schema(Ros2Distro::Jazzy).contains("MeshFile mesh_file"));
        assert!(!marker_array_schema(Ros2Distro::Humble).contains("texture"));
    }
}
