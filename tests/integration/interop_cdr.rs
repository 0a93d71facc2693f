//! CDR interop against code no one here wrote: rosbags (and mcap_ros2 for
//! the schemas), both directions, byte for byte.
//!
//! Needs the Python venv (see `tests/integration/common/python.rs`); skips loudly without one.

use crate::common::python;

use std::collections::BTreeSet;
use std::fmt::Debug;

use kata::wire::msg::{
    decode, encode, Bool, CompressedImage, Float64MultiArray, Header, Image, JointState,
    MultiArrayDimension, MultiArrayLayout, Point, Pose, PoseStamped, Quaternion, RosMessage,
    StringMsg, Time,
};
use serde_json::{json, Value};

const SCRIPT: &str = "ros2_cdr.py";

fn from_hex(hex: &str) -> Vec<u8> {
    assert!(hex.len().is_multiple_of(2), "odd hex length");
    (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).expect("hex digit"))
        .collect()
}

fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Decode one rosbags case as `M`: the same fields, and kata's re-encoding
/// equals rosbags' little-endian bytes; the big-endian bytes decode the same.
fn check_rosbags_case<M: RosMessage + Debug>(case: &Value) {
    let name = case["name"].as_str().unwrap();
    let le = from_hex(case["le"].as_str().unwrap());
    let be = from_hex(case["be"].as_str().unwrap());
    let msg: M = decode(&le).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(
        serde_json::to_value(&msg).unwrap(),
        case["fields"],
        "{name}: fields"
    );
    assert_eq!(
        to_hex(&encode(&msg).unwrap()),
        to_hex(&le),
        "{name}: kata re-encoding differs from rosbags"
    );
    let from_be: M = decode(&be).unwrap_or_else(|e| panic!("{name} (big endian): {e}"));
    assert_eq!(
        to_hex(&encode(&from_be).unwrap()),
        to_hex(&le),
        "{name}: big endian decodes differently"
    );
}

#[test]
fn rosbags_encodings_decode_to_the_same_values_and_reencode_identically() {
    let Some(py) = python::interpreter("interop_cdr") else {
        return;
    };
    let out = python::run(&py, &python::script(SCRIPT), &["serialize"], "");
    let doc: Value = serde_json::from_str(&out).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    let mut types = BTreeSet::new();
    for case in cases {
        let ty = case["type"].as_str().unwrap();
        types.insert(ty.to_string());
        match ty {
            JointState::TYPE_NAME => check_rosbags_case::<JointState>(case),
            Float64MultiArray::TYPE_NAME => check_rosbags_case::<Float64MultiArray>(case),
            Image::TYPE_NAME => check_rosbags_case::<Image>(case),
            CompressedImage::TYPE_NAME => check_rosbags_case::<CompressedImage>(case),
            Bool::TYPE_NAME => check_rosbags_case::<Bool>(case),
            StringMsg::TYPE_NAME => check_rosbags_case::<StringMsg>(case),
            Header::TYPE_NAME => check_rosbags_case::<Header>(case),
            PoseStamped::TYPE_NAME => check_rosbags_case::<PoseStamped>(case),
            other => panic!("script sent an unexpected type {other}"),
        }
    }
    assert_eq!(types.len(), 8, "every message type is covered: {types:?}");
    assert!(cases.len() >= 15, "{} cases", cases.len());
}

/// One kata-encoded case for the script.
fn case<M: RosMessage>(name: &str, msg: &M) -> Value {
    json!({
        "name": name,
        "type": M::TYPE_NAME,
        "hex": to_hex(&encode(msg).unwrap()),
        "schema": M::SCHEMA,
        "fields": serde_json::to_value(msg).unwrap(),
    })
}

fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame_id.into(),
    }
}

fn kata_cases() -> Vec<Value> {
    let image_data: Vec<u8> = (0..96 * 96 * 3).map(|i| (i * 13 + 5) as u8).collect();
    vec![
        case(
            "joint_state",
            &JointState {
                header: header(1_700_000_001, 5, "base_link"),
                name: (0..7).map(|i| format!("joint_{i}")).collect(),
                position: vec![0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 1e-310],
                velocity: vec![1.0; 7],
                effort: vec![],
            },
        ),
        case(
            "joint_state_non_ascii",
            &JointState {
                header: header(2, 999_999_999, "Kamera/äöü/相机"),
                name: vec!["é".into(), String::new()],
                position: vec![f64::MAX, f64::MIN_POSITIVE],
                velocity: vec![],
                effort: vec![-0.0, 42.0],
            },
        ),
        case(
            "joint_state_non_finite",
            &JointState {
                header: header(0, 0, ""),
                name: vec!["a".into()],
                position: vec![f64::NAN],
                velocity: vec![f64::INFINITY],
                effort: vec![f64::NEG_INFINITY],
            },
        ),
        case("joint_state_empty", &JointState::default()),
        case(
            "forward_command",
            &Float64MultiArray::from_slice(&[0.25, 0.3, -0.35]),
        ),
        case(
            "float64_multi_array_dims",
            &Float64MultiArray {
                layout: MultiArrayLayout {
                    dim: vec![
                        MultiArrayDimension {
                            label: "rows".into(),
                            size: 2,
                            stride: 4,
                        },
                        MultiArrayDimension {
                            label: "cols".into(),
                            size: 2,
                            stride: 2,
                        },
                    ],
                    data_offset: 0,
                },
                data: vec![1.0, 2.0, 3.0, 4.0],
            },
        ),
        case(
            "image_rgb8_96",
            &Image {
                header: header(3, 4, "camera"),
                height: 96,
                width: 96,
                encoding: "rgb8".into(),
                is_bigendian: 0,
                step: 96 * 3,
                data: image_data,
            },
        ),
        case(
            "image_odd",
            &Image {
                header: header(3, 4, "c"),
                height: 2,
                width: 1,
                encoding: "mono8".into(),
                is_bigendian: 1,
                step: 1,
                data: vec![200, 100],
            },
        ),
        case(
            "compressed_image",
            &CompressedImage {
                header: header(9, 8, "wrist"),
                format: "png".into(),
                data: vec![0x89, b'P', b'N', b'G', 13, 10, 26],
            },
        ),
        case("bool_true", &Bool { data: true }),
        case("bool_false", &Bool { data: false }),
        case(
            "string",
            &StringMsg {
                data: "running: Übung 3 – 練習".into(),
            },
        ),
        case("string_empty", &StringMsg::default()),
        case("header", &header(11, 12, "map")),
        case(
            "pose_stamped",
            &PoseStamped {
                header: header(1_700_000_003, 7, "tracker"),
                pose: Pose {
                    position: Point {
                        x: -0.3,
                        y: 0.25,
                        z: 1.5,
                    },
                    orientation: Quaternion {
                        x: 0.5,
                        y: -0.5,
                        z: 0.5,
                        w: 0.5,
                    },
                },
            },
        ),
    ]
}

#[test]
fn kata_encodings_decode_in_rosbags_and_with_kata_schemas_in_mcap() {
    let Some(py) = python::interpreter("interop_cdr") else {
        return;
    };
    let cases = kata_cases();
    let input = serde_json::to_string(&cases).unwrap();
    let out = python::run(&py, &python::script(SCRIPT), &["decode"], &input);
    let results: Vec<Value> = serde_json::from_str(&out).unwrap();
    assert_eq!(results.len(), cases.len());
    for (case, result) in cases.iter().zip(&results) {
        let name = case["name"].as_str().unwrap();
        assert_eq!(result["name"], case["name"]);
        assert_eq!(result["rosbags"], case["fields"], "{name}: rosbags fields");
        assert_eq!(
            result["reencoded"], case["hex"],
            "{name}: rosbags re-encoding differs from kata's bytes"
        );
        assert_eq!(
            result["mcap"], case["fields"],
            "{name}: mcap_ros2 with kata's schema decodes differently"
        );
    }
}
