//! Standard ROS 2 messages as they travel on the wire: CDR (XCDR1) with the
//! 4-byte encapsulation header, exactly as `zenoh-bridge-ros2dds` carries
//! DDS samples, so a ROS 2 robot needs no kata code.
//!
//! Each message is a plain struct whose fields are in the `.msg` file's
//! order (CDR has no field names; order is the format). [`encode`] writes
//! little endian (`00 01 00 00`); [`decode`] reads little and big endian
//! (`00 00`) and turns every malformed input into a [`WireError`]. Like
//! rosbags, it accepts up to 3 trailing padding bytes and does not check
//! that a string's last byte is its NUL terminator (that byte is dropped).
//!
//! [`RosMessage::SCHEMA`] is the `ros2msg` text MCAP and rosbag2 store for a
//! type: its definition, then every dependency under an 80-`=` delimiter and
//! a `MSG: pkg/Name` line, depth first, each type once.

use std::io;

use byteorder::{BigEndian, ByteOrder, LittleEndian};
use cdr_encoding::{CdrDeserializer, CdrSerializer};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Length of the encapsulation header in front of every CDR payload [bytes].
pub const ENCAPSULATION_LEN: usize = 4;

/// Encapsulation header of what [`encode`] writes: plain CDR, little endian, no options.
pub const CDR_LE_ENCAPSULATION: [u8; ENCAPSULATION_LEN] = [0x00, 0x01, 0x00, 0x00];

/// Most padding bytes accepted after a message [bytes]: DDS pads payloads to a
/// multiple of 4, and rosbags accepts the same.
pub const MAX_TRAILING_PADDING: usize = 3;

/// Largest payload [`encode`] writes [bytes]: CDR lengths are 32-bit.
pub const MAX_PAYLOAD_LEN: usize = u32::MAX as usize;

/// A ROS 2 message type kata can put on and take off the wire.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Full type name, e.g. `sensor_msgs/msg/JointState`.
    const TYPE_NAME: &'static str;
    /// The `ros2msg` schema text (definition and dependencies) MCAP stores.
    const SCHEMA: &'static str;
    /// Roughly how many bytes this message encodes to, to size the buffer once [bytes].
    fn encoded_len_hint(&self) -> usize {
        64
    }
}

/// Bytes that are not a valid CDR encoding of the expected message, or a
/// message too large to encode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than the encapsulation header.
    #[error("{type_name}: {len} bytes is shorter than the 4-byte CDR encapsulation header")]
    TooShort {
        /// Expected message type.
        type_name: &'static str,
        /// Bytes received.
        len: usize,
    },
    /// The representation identifier is not plain CDR.
    #[error(
        "{type_name}: encapsulation {:02x} {:02x} is not plain CDR (00 01 little endian or 00 00 big endian)",
        .id[0], .id[1]
    )]
    UnknownEncapsulation {
        /// Expected message type.
        type_name: &'static str,
        /// The first two bytes.
        id: [u8; 2],
    },
    /// The input ended inside a field (or a length prefix points past the end).
    #[error(
        "{type_name}: truncated: a field at byte {offset} runs past the end of the {len} bytes"
    )]
    Truncated {
        /// Expected message type.
        type_name: &'static str,
        /// Where decoding stopped, counted from the start of the header [bytes].
        offset: usize,
        /// Bytes received.
        len: usize,
    },
    /// A `bool` byte that is neither 0 nor 1.
    #[error("{type_name}: bool before byte {offset} is {value}, expected 0 or 1")]
    BadBool {
        /// Expected message type.
        type_name: &'static str,
        /// End of the field, counted from the start of the header [bytes].
        offset: usize,
        /// The byte found.
        value: u8,
    },
    /// A string that is not UTF-8.
    #[error("{type_name}: string ending at byte {offset} is not valid UTF-8")]
    BadUtf8 {
        /// Expected message type.
        type_name: &'static str,
        /// End of the field, counted from the start of the header [bytes].
        offset: usize,
    },
    /// More bytes after the message than alignment padding explains.
    #[error(
        "{type_name}: {extra} bytes left after the message (at most 3 padding bytes are allowed); wrong message type?"
    )]
    TrailingBytes {
        /// Expected message type.
        type_name: &'static str,
        /// Bytes left over.
        extra: usize,
    },
    /// Any other decoding failure.
    #[error("{type_name}: malformed at byte {offset}: {message}")]
    Malformed {
        /// Expected message type.
        type_name: &'static str,
        /// Where decoding stopped, counted from the start of the header [bytes].
        offset: usize,
        /// The decoder's message.
        message: String,
    },
    /// The encoder refused the message (not expected for the types here).
    #[error("{type_name}: cannot encode: {message}")]
    Encode {
        /// Message type.
        type_name: &'static str,
        /// The encoder's message.
        message: String,
    },
    /// The message does not fit CDR's 32-bit lengths.
    #[error("{type_name}: message too large for CDR (a payload over 4 GiB)")]
    TooLarge {
        /// Message type.
        type_name: &'static str,
    },
}

/// Encode `msg` as CDR little endian with its encapsulation header.
pub fn encode<M: RosMessage>(msg: &M) -> Result<Vec<u8>, WireError> {
    let mut out = Vec::with_capacity(ENCAPSULATION_LEN + msg.encoded_len_hint());
    encode_into(msg, &mut out)?;
    Ok(out)
}

/// Encode `msg` into `out` (cleared first), reusing its allocation. On error
/// `out` holds no valid message.
pub fn encode_into<M: RosMessage>(msg: &M, out: &mut Vec<u8>) -> Result<(), WireError> {
    out.clear();
    out.reserve(ENCAPSULATION_LEN + msg.encoded_len_hint());
    out.extend_from_slice(&CDR_LE_ENCAPSULATION);
    let writer = CappedWriter {
        out,
        room: MAX_PAYLOAD_LEN,
    };
    // Alignment counts from the serializer's own start, i.e. after the header,
    // as CDR encapsulation requires.
    let mut ser = CdrSerializer::<_, LittleEndian>::new(writer);
    msg.serialize(&mut ser).map_err(|e| match e {
        cdr_encoding::Error::Io(_) => WireError::TooLarge {
            type_name: M::TYPE_NAME,
        },
        other => WireError::Encode {
            type_name: M::TYPE_NAME,
            message: other.to_string(),
        },
    })
}

/// Decode a message of type `M` from `bytes` (header included), little or big endian.
pub fn decode<M: RosMessage>(bytes: &[u8]) -> Result<M, WireError> {
    let type_name = M::TYPE_NAME;
    let Some((header, body)) = bytes.split_first_chunk::<ENCAPSULATION_LEN>() else {
        return Err(WireError::TooShort {
            type_name,
            len: bytes.len(),
        });
    };
    // Bytes 2..4 are options (XTypes: padding count); plain CDR needs none of them.
    match [header[0], header[1]] {
        [0x00, 0x01] => decode_body::<M, LittleEndian>(body),
        [0x00, 0x00] => decode_body::<M, BigEndian>(body),
        id => Err(WireError::UnknownEncapsulation { type_name, id }),
    }
}

/// Decode the payload after the header in byte order `BO`.
fn decode_body<M: RosMessage, BO: ByteOrder>(body: &[u8]) -> Result<M, WireError> {
    let type_name = M::TYPE_NAME;
    let len = body.len() + ENCAPSULATION_LEN;
    let mut de = CdrDeserializer::<BO>::new(body);
    // No size hints reach serde's Vec visitors from this deserializer, and
    // strings and byte buffers are length-checked against the input before
    // they are copied, so a bogus length prefix allocates nothing.
    let decoded = M::deserialize(&mut de);
    let offset = de.bytes_consumed() + ENCAPSULATION_LEN;
    let msg = decoded.map_err(|e| match e {
        cdr_encoding::Error::Eof => WireError::Truncated {
            type_name,
            offset,
            len,
        },
        cdr_encoding::Error::BadBoolean(value) => WireError::BadBool {
            type_name,
            offset,
            value,
        },
        cdr_encoding::Error::BadUTF8(_) => WireError::BadUtf8 { type_name, offset },
        other => WireError::Malformed {
            type_name,
            offset,
            message: other.to_string(),
        },
    })?;
    let extra = len - offset;
    if extra > MAX_TRAILING_PADDING {
        return Err(WireError::TrailingBytes { type_name, extra });
    }
    Ok(msg)
}

/// Appends to a `Vec`, refusing to grow the payload past `room` bytes, so no
/// CDR length field can silently wrap.
struct CappedWriter<'a> {
    out: &'a mut Vec<u8>,
    room: usize,
}

impl io::Write for CappedWriter<'_> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if buf.len() > self.room {
            return Err(io::Error::other("CDR payload over 4 GiB"));
        }
        self.room -= buf.len();
        self.out.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

// --- schema texts ----------------------------------------------------------
//
// Each `.msg` definition once, as a macro so `concat!` can build every
// type's full schema at compile time.

/// The 80-character delimiter line before each dependency.
macro_rules! delimiter {
    () => {
        "\n================================================================================\n"
    };
}
macro_rules! time_def {
    () => {
        "int32 sec\nuint32 nanosec"
    };
}
macro_rules! header_def {
    () => {
        "builtin_interfaces/Time stamp\nstring frame_id"
    };
}
/// `std_msgs/Header` and its dependencies, as they follow a message that has a header.
macro_rules! header_deps {
    () => {
        concat!(
            delimiter!(),
            "MSG: std_msgs/Header\n",
            header_def!(),
            delimiter!(),
            "MSG: builtin_interfaces/Time\n",
            time_def!()
        )
    };
}
macro_rules! dimension_def {
    () => {
        "string label\nuint32 size\nuint32 stride"
    };
}
macro_rules! layout_def {
    () => {
        "MultiArrayDimension[] dim\nuint32 data_offset"
    };
}

// --- messages --------------------------------------------------------------

/// `builtin_interfaces/msg/Time`: a time since the epoch, as seconds and nanoseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds [s]; negative before the epoch.
    pub sec: i32,
    /// Nanoseconds added to `sec` [ns], in `0..1_000_000_000` when well formed.
    pub nanosec: u32,
}

/// Nanoseconds per second.
const NANOS_PER_SEC: u64 = 1_000_000_000;

impl Time {
    /// The earliest representable time (`i32::MIN` seconds).
    pub const MIN: Time = Time {
        sec: i32::MIN,
        nanosec: 0,
    };
    /// The latest well-formed time (`i32::MAX` seconds and 999 999 999 ns).
    pub const MAX: Time = Time {
        sec: i32::MAX,
        nanosec: 999_999_999,
    };
    /// The time `seconds` [s] after the epoch, rounded to the nanosecond;
    /// saturates at the `i32` seconds range, NaN gives zero.
    pub fn from_secs_f64(seconds: f64) -> Time {
        if seconds.is_nan() {
            return Time::default();
        }
        let mut whole = seconds.floor();
        // In [0, 1e9]; 1e9 only by rounding up, carried into the seconds.
        let mut nanos = ((seconds - whole) * 1e9).round();
        if nanos >= 1e9 {
            whole += 1.0;
            nanos = 0.0;
        }
        if whole < f64::from(i32::MIN) {
            Time::MIN
        } else if whole > f64::from(i32::MAX) {
            Time::MAX
        } else {
            Time {
                sec: whole as i32,
                nanosec: nanos as u32,
            }
        }
    }
    /// Seconds since the epoch [s].
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
    /// The time `nanos` [ns] after the epoch; saturates at `i32::MAX` seconds.
    pub fn from_nanos(nanos: u64) -> Time {
        let sec = nanos / NANOS_PER_SEC;
        match i32::try_from(sec) {
            Ok(sec) => Time {
                sec,
                nanosec: (nanos % NANOS_PER_SEC) as u32,
            },
            Err(_) => Time::MAX,
        }
    }
    /// Nanoseconds since the epoch [ns]; times before the epoch give 0.
    pub fn as_nanos(&self) -> u64 {
        match u64::try_from(self.sec) {
            // Cannot overflow: i32::MAX * 1e9 + u32::MAX < u64::MAX.
            Ok(sec) => sec * NANOS_PER_SEC + u64::from(self.nanosec),
            Err(_) => 0,
        }
    }
}

impl RosMessage for Time {
    const TYPE_NAME: &'static str = "builtin_interfaces/msg/Time";
    const SCHEMA: &'static str = time_def!();
}

/// `std_msgs/msg/Header`: when and in which coordinate frame data was taken.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame the data is in.
    pub frame_id: String,
}

impl RosMessage for Header {
    const TYPE_NAME: &'static str = "std_msgs/msg/Header";
    const SCHEMA: &'static str = concat!(
        header_def!(),
        delimiter!(),
        "MSG: builtin_interfaces/Time\n",
        time_def!()
    );
    fn encoded_len_hint(&self) -> usize {
        16 + self.frame_id.len()
    }
}

/// `sensor_msgs/msg/JointState`: named joints with position [rad or m],
/// velocity [rad/s or m/s] and effort [N m or N]; each array empty or as long as `name`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Joint positions [rad or m].
    pub position: Vec<f64>,
    /// Joint velocities [rad/s or m/s].
    pub velocity: Vec<f64>,
    /// Joint efforts [N m or N].
    pub effort: Vec<f64>,
}

impl RosMessage for JointState {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/JointState";
    const SCHEMA: &'static str = concat!(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort",
        header_deps!()
    );
    fn encoded_len_hint(&self) -> usize {
        let names: usize = self.name.iter().map(|n| n.len() + 8).sum();
        self.header.encoded_len_hint()
            + names
            + 8 * (self.position.len() + self.velocity.len() + self.effort.len())
            + 32
    }
}

/// `std_msgs/msg/MultiArrayDimension`: one dimension of a multi-array layout.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// Name of the dimension.
    pub label: String,
    /// Number of elements along it.
    pub size: u32,
    /// Elements spanned by one step along it (product of this and inner sizes).
    pub stride: u32,
}

impl RosMessage for MultiArrayDimension {
    const TYPE_NAME: &'static str = "std_msgs/msg/MultiArrayDimension";
    const SCHEMA: &'static str = dimension_def!();
}

/// `std_msgs/msg/MultiArrayLayout`: how a flat multi-array's data is shaped.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// Dimensions, outermost first; empty for a plain vector.
    pub dim: Vec<MultiArrayDimension>,
    /// Elements to skip at the start of `data`.
    pub data_offset: u32,
}

impl RosMessage for MultiArrayLayout {
    const TYPE_NAME: &'static str = "std_msgs/msg/MultiArrayLayout";
    const SCHEMA: &'static str = concat!(
        layout_def!(),
        delimiter!(),
        "MSG: std_msgs/MultiArrayDimension\n",
        dimension_def!()
    );
}

/// `std_msgs/msg/Float64MultiArray`: the command of ros2_control's forward
/// command controllers, one value per joint in the controller's joint order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// Shape of `data`; forward command controllers ignore it.
    pub layout: MultiArrayLayout,
    /// The values, in the units of the controlled interface.
    pub data: Vec<f64>,
}

impl Float64MultiArray {
    /// A plain vector of `values` with an empty layout, as ros2_control expects.
    pub fn from_slice(values: &[f64]) -> Float64MultiArray {
        Float64MultiArray {
            layout: MultiArrayLayout::default(),
            data: values.to_vec(),
        }
    }
}

impl RosMessage for Float64MultiArray {
    const TYPE_NAME: &'static str = "std_msgs/msg/Float64MultiArray";
    const SCHEMA: &'static str = concat!(
        "MultiArrayLayout layout\nfloat64[] data",
        delimiter!(),
        "MSG: std_msgs/MultiArrayLayout\n",
        layout_def!(),
        delimiter!(),
        "MSG: std_msgs/MultiArrayDimension\n",
        dimension_def!()
    );
    fn encoded_len_hint(&self) -> usize {
        let dims: usize = self.layout.dim.iter().map(|d| d.label.len() + 16).sum();
        dims + 8 * self.data.len() + 24
    }
}

/// `sensor_msgs/msg/Image`: an uncompressed image, rows top to bottom.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and camera frame.
    pub header: Header,
    /// Rows [px].
    pub height: u32,
    /// Columns [px].
    pub width: u32,
    /// Pixel encoding, e.g. `rgb8`, `bgr8`, `mono8`.
    pub encoding: String,
    /// 1 if multi-byte pixel values are big endian, else 0.
    pub is_bigendian: u8,
    /// Length of one row [bytes].
    pub step: u32,
    /// Pixels, `step * height` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for Image {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/Image";
    const SCHEMA: &'static str = concat!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data",
        header_deps!()
    );
    fn encoded_len_hint(&self) -> usize {
        self.header.encoded_len_hint() + self.encoding.len() + self.data.len() + 32
    }
}

/// `sensor_msgs/msg/CompressedImage`: a JPEG or PNG image.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and camera frame.
    pub header: Header,
    /// Compression, e.g. `jpeg` or `png`.
    pub format: String,
    /// The compressed image file's bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/CompressedImage";
    const SCHEMA: &'static str = concat!(
        "std_msgs/Header header\nstring format\nuint8[] data",
        header_deps!()
    );
    fn encoded_len_hint(&self) -> usize {
        self.header.encoded_len_hint() + self.format.len() + self.data.len() + 16
    }
}

/// `std_msgs/msg/Bool`: one flag (kata's e-stop topic).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Bool {
    /// The flag.
    pub data: bool,
}

impl RosMessage for Bool {
    const TYPE_NAME: &'static str = "std_msgs/msg/Bool";
    const SCHEMA: &'static str = "bool data";
    fn encoded_len_hint(&self) -> usize {
        1
    }
}

/// `std_msgs/msg/Float64`: one number (a simulator's probes, e.g. the PR2
/// box's lid angle [rad]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}

impl RosMessage for Float64 {
    const TYPE_NAME: &'static str = "std_msgs/msg/Float64";
    const SCHEMA: &'static str = "float64 data";
    fn encoded_len_hint(&self) -> usize {
        8
    }
}

/// `std_msgs/msg/String`: one text (kata's status topic). Named so it does
/// not shadow Rust's `String`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

impl RosMessage for StringMsg {
    const TYPE_NAME: &'static str = "std_msgs/msg/String";
    const SCHEMA: &'static str = "string data";
    fn encoded_len_hint(&self) -> usize {
        self.data.len() + 5
    }
}

macro_rules! point_def {
    () => {
        "float64 x\nfloat64 y\nfloat64 z"
    };
}
macro_rules! quaternion_def {
    () => {
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
    };
}

/// `geometry_msgs/msg/Point`: a position [m].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x [m].
    pub x: f64,
    /// y [m].
    pub y: f64,
    /// z [m].
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`: an orientation as a unit quaternion
/// (`w` the scalar part).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// Vector part, x.
    pub x: f64,
    /// Vector part, y.
    pub y: f64,
    /// Vector part, z.
    pub z: f64,
    /// Scalar part.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity, as the `.msg` file's defaults say.
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`: a position [m] and an orientation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Where [m].
    pub position: Point,
    /// Which way it is turned.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`: a pose in a frame at a time (a VIVE
/// tracker's or controller's pose, as ROS 2 drivers publish it).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and the frame the pose is in.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseStamped";
    const SCHEMA: &'static str = concat!(
        "std_msgs/Header header\nPose pose",
        header_deps!(),
        delimiter!(),
        "MSG: geometry_msgs/Pose\n",
        "Point position\nQuaternion orientation",
        delimiter!(),
        "MSG: geometry_msgs/Point\n",
        point_def!(),
        delimiter!(),
        "MSG: geometry_msgs/Quaternion\n",
        quaternion_def!()
    );
    fn encoded_len_hint(&self) -> usize {
        self.header.encoded_len_hint() + 64
    }
}

#[cfg(test)]
mod tests;
