//! ROS 2's conventions, as rosbag2 writes them into MCAP: messages in CDR
//! (`cdr` message encoding: a 4-byte encapsulation header, then the body,
//! aligned from the body's start) and schemas as `.msg` text (`ros2msg`:
//! the type's definition, then each nested type after a line of 80 `=` and
//! `MSG: pkg/Type`).
//!
//! This module holds the standard messages the log uses
//! (`sensor_msgs/msg/JointState`, `std_msgs/msg/String`,
//! `rcl_interfaces/msg/Log`) and the encoding, done by the `cdr-encoding`
//! crate (RustDDS's serde CDR). npd-rt's own message types are in
//! [`crate::records`]. Pure: no I/O, no clock. Depends on nothing else in
//! the crate.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

/// The encapsulation header of little-endian plain CDR (`CDR_LE`), which
/// starts every message.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The MCAP message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "cdr";
/// The MCAP schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// The MCAP profile of a rosbag2 file.
pub const PROFILE: &str = "ros2";

/// The line between a type's definition and each nested type's.
const SEPARATOR: &str =
    "================================================================================";

/// `builtin_interfaces/msg/Time`, as it is nested.
const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";

/// Writes `msg` into `buf` (emptied first) as a CDR message: the
/// encapsulation header, then the body.
pub fn encode<T: Serialize>(buf: &mut Vec<u8>, msg: &T) -> Result<(), String> {
    buf.clear();
    buf.extend_from_slice(&CDR_LE);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *buf, msg).map_err(|e| e.to_string())
}

/// Reads a CDR message (either byte order, as its header says).
pub fn decode<T: for<'de> Deserialize<'de>>(data: &[u8]) -> Result<T, String> {
    let (header, body) = data
        .split_at_checked(4)
        .ok_or_else(|| format!("{} bytes: no CDR encapsulation header", data.len()))?;
    let read = match header[..2] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        _ => return Err(format!("encapsulation {header:02x?} is not plain CDR")),
    };
    read.map(|(value, _)| value).map_err(|e| e.to_string())
}

/// A schema's `ros2msg` text: `main`'s definition, then each nested type
/// (name, definition) after the separator.
pub fn schema_text(main: &str, nested: &[(&str, &str)]) -> String {
    let mut text = main.to_owned();
    for (name, def) in nested {
        text.push_str(&format!("{SEPARATOR}\nMSG: {name}\n{def}"));
    }
    text
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// From ns since the epoch (seconds wrap in 2106, as in ROS 2).
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Header<'a> {
    /// Time of the data.
    pub stamp: Time,
    /// Frame of the data.
    pub frame_id: &'a str,
}

/// `sensor_msgs/msg/JointState` as written (borrowed: writing allocates
/// nothing).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointState<'a> {
    /// Time of the state, frame `""`.
    pub header: Header<'a>,
    /// Joint names.
    pub name: &'a [String],
    /// Positions, rad.
    pub position: &'a [f64],
    /// Velocities, rad/s.
    pub velocity: &'a [f64],
    /// Torques, N·m.
    pub effort: &'a [f64],
}

/// `sensor_msgs/msg/JointState`'s definition, with its nested types.
pub fn joint_state_schema() -> String {
    schema_text(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        &[
            (
                "std_msgs/Header",
                "builtin_interfaces/Time stamp\nstring frame_id\n",
            ),
            ("builtin_interfaces/Time", TIME_MSG),
        ],
    )
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`, (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transform {
    /// The child's origin in the parent frame.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransformStamped<'a> {
    /// Time, and the parent frame.
    pub header: Header<'a>,
    /// The child frame.
    pub child_frame_id: &'a str,
    /// Parent to child.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TfMessage<'a> {
    /// The transforms.
    pub transforms: &'a [TransformStamped<'a>],
}

/// `tf2_msgs/msg/TFMessage`'s definition, with its nested types.
pub fn tf_message_schema() -> String {
    schema_text(
        "geometry_msgs/TransformStamped[] transforms\n",
        &[
            (
                "geometry_msgs/TransformStamped",
                "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
            ),
            (
                "std_msgs/Header",
                "builtin_interfaces/Time stamp\nstring frame_id\n",
            ),
            ("builtin_interfaces/Time", TIME_MSG),
            (
                "geometry_msgs/Transform",
                "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
            ),
            ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
            (
                "geometry_msgs/Quaternion",
                "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
            ),
        ],
    )
}

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

/// `std_msgs/msg/String`'s definition.
pub const STRING_SCHEMA: &str = "string data\n";

/// `rcl_interfaces/msg/Log`: a line of `/rosout`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// Time of the event.
    pub stamp: Time,
    /// [`level`].
    pub level: u8,
    /// Who said it (`plant`, `controller`, `recorder`).
    pub name: String,
    /// The line.
    pub msg: String,
    /// Unused.
    pub file: String,
    /// Unused.
    pub function: String,
    /// Unused.
    pub line: u32,
}

/// The levels of [`Log`].
pub mod level {
    /// Debug.
    pub const DEBUG: u8 = 10;
    /// Information.
    pub const INFO: u8 = 20;
    /// Warning.
    pub const WARN: u8 = 30;
    /// Error.
    pub const ERROR: u8 = 40;
    /// Fatal.
    pub const FATAL: u8 = 50;
}

/// `rcl_interfaces/msg/Log`'s definition.
pub fn log_schema() -> String {
    schema_text(
        "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n\
         builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\nstring function\nuint32 line\n",
        &[("builtin_interfaces/Time", TIME_MSG)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A JointState counted by hand from the CDR rules (XCDR1: primitives
    /// aligned to their size from the body's start; strings are a u32
    /// length with the NUL, the bytes and the NUL; sequences a u32 count).
    #[test]
    fn joint_state_bytes_are_the_ones_counted_by_hand() {
        let mut buf = Vec::new();
        let msg = JointState {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "",
            },
            name: &["j".to_owned()],
            position: &[0.5],
            velocity: &[],
            effort: &[],
        };
        encode(&mut buf, &msg).unwrap();
        let mut want = vec![0, 1, 0, 0]; // CDR_LE
        want.extend([1, 0, 0, 0, 2, 0, 0, 0]); // stamp
        want.extend([1, 0, 0, 0, 0]); // frame_id "": length 1, NUL
        want.extend([0, 0, 0]); // pad to 4 (body offset 13 -> 16)
        want.extend([1, 0, 0, 0, 2, 0, 0, 0, b'j', 0]); // name: 1 string "j"
        want.extend([0, 0]); // pad to 4 (26 -> 28)
        want.extend([1, 0, 0, 0]); // position: 1 element
        want.extend(0.5f64.to_le_bytes()); // at body offset 32: aligned
        want.extend([0, 0, 0, 0, 0, 0, 0, 0]); // velocity, effort: empty
        assert_eq!(buf, want);
    }

    #[test]
    fn a_log_line_round_trips_and_big_endian_reads() {
        let line = Log {
            stamp: Time::from_ns(1_700_000_000_123_456_789),
            level: level::WARN,
            name: "plant".into(),
            msg: "deadline_miss at step 3".into(),
            file: String::new(),
            function: String::new(),
            line: 0,
        };
        let mut buf = Vec::new();
        encode(&mut buf, &line).unwrap();
        assert_eq!(decode::<Log>(&buf).unwrap(), line);
        let s = StringMsg { data: "ab".into() };
        let mut be = vec![0, 0, 0, 0];
        be.extend([0, 0, 0, 3, b'a', b'b', 0]);
        assert_eq!(decode::<StringMsg>(&be).unwrap(), s);
        assert!(decode::<StringMsg>(&[0, 1]).is_err());
        assert!(decode::<StringMsg>(&[0, 7, 0, 0, 1, 0, 0, 0, 0]).is_err());
    }

    #[test]
    fn nested_types_follow_the_separator() {
        let s = joint_state_schema();
        assert!(s.starts_with("std_msgs/Header header\n"));
        assert!(s.contains(&format!("\n{SEPARATOR}\nMSG: std_msgs/Header\n")));
        assert!(s.ends_with("MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"));
        assert_eq!(SEPARATOR.len(), 80);
    }
}
