use super::*;
use proptest::prelude::*;

/// The payload after the encapsulation header.
fn body(bytes: &[u8]) -> &[u8] {
    &bytes[ENCAPSULATION_LEN..]
}

/// `msg` encoded big endian with its `00 00 00 00` encapsulation header.
fn encode_be<M: RosMessage>(msg: &M) -> Vec<u8> {
    let mut out = vec![0, 0, 0, 0];
    out.extend(cdr_encoding::to_vec::<M, BigEndian>(msg).unwrap());
    out
}

fn small_joint_state() -> JointState {
    JointState {
        header: Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "a".into(),
        },
        name: vec!["j0".into(), "j1".into()],
        position: vec![1.5],
        velocity: vec![0.25],
        effort: vec![-2.0],
    }
}

#[test]
fn joint_state_has_the_hand_computed_layout() {
    // Offsets count from the end of the encapsulation header.
    #[rustfmt::skip]
    let expected: Vec<u8> = vec![
        0x00, 0x01, 0x00, 0x00,                         // encapsulation: CDR LE
        0x01, 0x00, 0x00, 0x00,                         //  0 stamp.sec = 1
        0x02, 0x00, 0x00, 0x00,                         //  4 stamp.nanosec = 2
        0x02, 0x00, 0x00, 0x00, b'a', 0x00,             //  8 frame_id: length 2 incl. NUL, "a\0"
        0x00, 0x00,                                     // 14 pad to 4
        0x02, 0x00, 0x00, 0x00,                         // 16 name: 2 strings
        0x03, 0x00, 0x00, 0x00, b'j', b'0', 0x00,       // 20 "j0\0"
        0x00,                                           // 27 pad to 4
        0x03, 0x00, 0x00, 0x00, b'j', b'1', 0x00,       // 28 "j1\0"
        0x00,                                           // 35 pad to 4
        0x01, 0x00, 0x00, 0x00,                         // 36 position: 1 value
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf8, 0x3f, // 40 1.5 (already 8-aligned)
        0x01, 0x00, 0x00, 0x00,                         // 48 velocity: 1 value
        0x00, 0x00, 0x00, 0x00,                         // 52 pad to 8
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xd0, 0x3f, // 56 0.25
        0x01, 0x00, 0x00, 0x00,                         // 64 effort: 1 value
        0x00, 0x00, 0x00, 0x00,                         // 68 pad to 8
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xc0, // 72 -2.0
    ];
    let msg = small_joint_state();
    assert_eq!(encode(&msg).unwrap(), expected);
    assert_eq!(decode::<JointState>(&expected).unwrap(), msg);
}

#[test]
fn big_endian_joint_state_has_the_same_layout_with_swapped_bytes() {
    let be = encode_be(&small_joint_state());
    assert_eq!(&be[..4], &[0, 0, 0, 0]);
    assert_eq!(&be[4..8], &[0, 0, 0, 1], "stamp.sec = 1, big endian");
    assert_eq!(be.len(), 80 + ENCAPSULATION_LEN);
    assert_eq!(
        &be[4 + 40..4 + 48],
        &[0x3f, 0xf8, 0, 0, 0, 0, 0, 0],
        "1.5 at the same 8-aligned offset"
    );
    assert_eq!(decode::<JointState>(&be).unwrap(), small_joint_state());
}

#[test]
fn bool_string_and_float_array_layouts() {
    assert_eq!(encode(&Bool { data: true }).unwrap(), [0, 1, 0, 0, 1]);
    // A float64 sits at offset 0 of the body: no padding after the header.
    let f = encode(&Float64 { data: 1.5 }).unwrap();
    assert_eq!(f[..4], [0, 1, 0, 0]);
    assert_eq!(f[4..], 1.5f64.to_le_bytes());
    assert_eq!(decode::<Float64>(&f).unwrap().data, 1.5);
    assert_eq!(
        encode(&StringMsg { data: "ok".into() }).unwrap(),
        [0, 1, 0, 0, 3, 0, 0, 0, b'o', b'k', 0]
    );
    assert_eq!(
        encode(&StringMsg::default()).unwrap(),
        [0, 1, 0, 0, 1, 0, 0, 0, 0],
        "an empty string is its NUL terminator"
    );
    #[rustfmt::skip]
    let expected: Vec<u8> = vec![
        0, 1, 0, 0,
        0, 0, 0, 0,             //  0 layout.dim: none
        0, 0, 0, 0,             //  4 layout.data_offset
        2, 0, 0, 0,             //  8 data: 2 values
        0, 0, 0, 0,             // 12 pad to 8
        0, 0, 0, 0, 0, 0, 0xf0, 0x3f, // 16 1.0
        0, 0, 0, 0, 0, 0, 0, 0x40,    // 24 2.0
    ];
    let cmd = Float64MultiArray::from_slice(&[1.0, 2.0]);
    assert_eq!(encode(&cmd).unwrap(), expected);
    assert_eq!(cmd.data, [1.0, 2.0]);
    assert!(cmd.layout.dim.is_empty());
}

#[test]
fn image_data_is_one_length_prefixed_block() {
    let img = Image {
        header: Header::default(),
        height: 1,
        width: 2,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 2,
        data: vec![7, 9],
    };
    let bytes = encode(&img).unwrap();
    // header: stamp 8, frame_id 4 + 1 (NUL), pad 3 -> 16; height 4, width 4 -> 24;
    // encoding 4 + 6 -> 34; is_bigendian 1 -> 35; pad 1, step 4 -> 40; data 4 + 2 -> 46.
    assert_eq!(bytes.len(), ENCAPSULATION_LEN + 46);
    assert_eq!(&body(&bytes)[35..40], &[0, 2, 0, 0, 0]);
    assert_eq!(&body(&bytes)[40..], &[2, 0, 0, 0, 7, 9]);
    assert_eq!(decode::<Image>(&bytes).unwrap(), img);
}

#[test]
fn encode_into_reuses_the_buffer_and_matches_encode() {
    let mut buf = vec![0xAA; 3];
    let msg = small_joint_state();
    encode_into(&msg, &mut buf).unwrap();
    assert_eq!(buf, encode(&msg).unwrap());
    encode_into(&Bool { data: false }, &mut buf).unwrap();
    assert_eq!(buf, [0, 1, 0, 0, 0]);
}

#[test]
fn short_and_unknown_encapsulations_are_named() {
    assert_eq!(
        decode::<Bool>(&[0, 1, 0]),
        Err(WireError::TooShort {
            type_name: "std_msgs/msg/Bool",
            len: 3
        })
    );
    // 00 07 is XCDR2 little endian, which ROS 2 does not use.
    let err = decode::<Bool>(&[0, 7, 0, 0, 1]).unwrap_err();
    assert_eq!(
        err,
        WireError::UnknownEncapsulation {
            type_name: "std_msgs/msg/Bool",
            id: [0, 7]
        }
    );
    assert!(err.to_string().contains("00 07"), "{err}");
}

#[test]
fn truncated_fields_say_where() {
    let bytes = encode(&small_joint_state()).unwrap();
    let err = decode::<JointState>(&bytes[..30]).unwrap_err();
    // Cut inside "j0\0" (bytes 24..27 after the header): its length prefix ends at 28.
    assert_eq!(
        err,
        WireError::Truncated {
            type_name: "sensor_msgs/msg/JointState",
            offset: 28,
            len: 30
        }
    );
    assert!(err.to_string().contains("sensor_msgs/msg/JointState"));
}

#[test]
fn bogus_length_prefixes_fail_without_allocating() {
    // frame_id claims 4 GiB.
    let mut s = vec![0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    s.extend([0xff, 0xff, 0xff, 0xff]);
    assert!(matches!(
        decode::<Header>(&s),
        Err(WireError::Truncated { offset: 16, .. })
    ));
    // name claims 4 billion strings, position 4 billion doubles, image data 4 GiB.
    // Default JointState: stamp, frame_id "" and padding, then the four counts.
    let mut js = encode(&JointState::default()).unwrap();
    assert_eq!(js.len(), ENCAPSULATION_LEN + 32);
    js[20..24].copy_from_slice(&[0xff; 4]);
    assert!(matches!(
        decode::<JointState>(&js),
        Err(WireError::Truncated { .. })
    ));
    let mut js = encode(&JointState::default()).unwrap();
    js[24..28].copy_from_slice(&[0xff; 4]);
    assert!(matches!(
        decode::<JointState>(&js),
        Err(WireError::Truncated { .. })
    ));
    let mut img = encode(&Image::default()).unwrap();
    let n = img.len();
    img[n - 4..].copy_from_slice(&[0xff; 4]);
    assert!(matches!(
        decode::<Image>(&img),
        Err(WireError::Truncated { .. })
    ));
}

#[test]
fn bad_bool_and_bad_utf8_are_errors() {
    assert_eq!(
        decode::<Bool>(&[0, 1, 0, 0, 2]),
        Err(WireError::BadBool {
            type_name: "std_msgs/msg/Bool",
            offset: 5,
            value: 2
        })
    );
    assert!(matches!(
        decode::<StringMsg>(&[0, 1, 0, 0, 2, 0, 0, 0, 0xff, 0]),
        Err(WireError::BadUtf8 { .. })
    ));
}

#[test]
fn up_to_three_padding_bytes_are_accepted_more_are_not() {
    let mut b = encode(&Bool { data: true }).unwrap();
    for _ in 0..MAX_TRAILING_PADDING {
        b.push(0);
        assert_eq!(decode::<Bool>(&b), Ok(Bool { data: true }));
    }
    b.push(0);
    assert_eq!(
        decode::<Bool>(&b),
        Err(WireError::TrailingBytes {
            type_name: "std_msgs/msg/Bool",
            extra: 4
        })
    );
}

#[test]
fn time_converts_to_and_from_seconds_and_nanoseconds() {
    let t = Time::from_secs_f64(1.5);
    assert_eq!(
        t,
        Time {
            sec: 1,
            nanosec: 500_000_000
        }
    );
    assert_eq!(t.as_secs_f64(), 1.5);
    assert_eq!(t.as_nanos(), 1_500_000_000);
    assert_eq!(Time::from_nanos(1_500_000_000), t);
    // ROS convention: -1.7 s is sec -2 plus 0.3 s.
    assert_eq!(
        Time::from_secs_f64(-1.7),
        Time {
            sec: -2,
            nanosec: 300_000_000
        }
    );
    // Rounding up to a whole second carries.
    assert_eq!(
        Time::from_secs_f64(2.999_999_999_9),
        Time { sec: 3, nanosec: 0 }
    );
    assert_eq!(Time::from_secs_f64(f64::NAN), Time::default());
    assert_eq!(Time::from_secs_f64(1e300), Time::MAX);
    assert_eq!(Time::from_secs_f64(f64::NEG_INFINITY), Time::MIN);
    assert_eq!(Time::from_nanos(u64::MAX), Time::MAX);
    assert_eq!(
        Time {
            sec: -1,
            nanosec: 5
        }
        .as_nanos(),
        0
    );
}

/// Each schema's `MSG:` sections, in order.
fn schema_sections(schema: &str) -> Vec<&str> {
    schema
        .lines()
        .filter_map(|l| l.strip_prefix("MSG: "))
        .collect()
}

#[test]
fn schemas_follow_the_ros2msg_layout() {
    let delim = "=".repeat(80);
    assert_eq!(
        JointState::SCHEMA,
        format!(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n\
             {delim}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
             {delim}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
        )
    );
    assert_eq!(
        schema_sections(Float64MultiArray::SCHEMA),
        ["std_msgs/MultiArrayLayout", "std_msgs/MultiArrayDimension"]
    );
    for schema in [Image::SCHEMA, CompressedImage::SCHEMA] {
        assert_eq!(
            schema_sections(schema),
            ["std_msgs/Header", "builtin_interfaces/Time"]
        );
    }
    assert_eq!(
        schema_sections(PoseStamped::SCHEMA),
        [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion"
        ]
    );
    assert!(schema_sections(Bool::SCHEMA).is_empty());
    assert_eq!(Bool::SCHEMA, "bool data");
    assert_eq!(StringMsg::SCHEMA, "string data");
    // Every delimiter line is exactly 80 '=' and followed by a MSG: line.
    for schema in [
        JointState::SCHEMA,
        Float64MultiArray::SCHEMA,
        Image::SCHEMA,
        CompressedImage::SCHEMA,
        Header::SCHEMA,
        MultiArrayLayout::SCHEMA,
        PoseStamped::SCHEMA,
    ] {
        let lines: Vec<&str> = schema.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if l.starts_with('=') {
                assert_eq!(*l, delim);
                assert!(lines[i + 1].starts_with("MSG: "), "{schema}");
            }
        }
    }
}

#[test]
fn type_names_are_full_ros2_names() {
    assert_eq!(JointState::TYPE_NAME, "sensor_msgs/msg/JointState");
    assert_eq!(
        Float64MultiArray::TYPE_NAME,
        "std_msgs/msg/Float64MultiArray"
    );
    assert_eq!(Image::TYPE_NAME, "sensor_msgs/msg/Image");
    assert_eq!(
        CompressedImage::TYPE_NAME,
        "sensor_msgs/msg/CompressedImage"
    );
    assert_eq!(Bool::TYPE_NAME, "std_msgs/msg/Bool");
    assert_eq!(StringMsg::TYPE_NAME, "std_msgs/msg/String");
    assert_eq!(Header::TYPE_NAME, "std_msgs/msg/Header");
    assert_eq!(Time::TYPE_NAME, "builtin_interfaces/msg/Time");
}

// --- properties ------------------------------------------------------------

fn time() -> impl Strategy<Value = Time> {
    (any::<i32>(), any::<u32>()).prop_map(|(sec, nanosec)| Time { sec, nanosec })
}

fn header() -> impl Strategy<Value = Header> {
    (time(), ".{0,12}").prop_map(|(stamp, frame_id)| Header { stamp, frame_id })
}

fn f64s() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(any::<f64>(), 0..6)
}

fn joint_state() -> impl Strategy<Value = JointState> {
    (
        header(),
        prop::collection::vec(".{0,8}", 0..5),
        f64s(),
        f64s(),
        f64s(),
    )
        .prop_map(|(header, name, position, velocity, effort)| JointState {
            header,
            name,
            position,
            velocity,
            effort,
        })
}

fn float_array() -> impl Strategy<Value = Float64MultiArray> {
    (
        prop::collection::vec(
            (".{0,6}", any::<u32>(), any::<u32>()).prop_map(|(label, size, stride)| {
                MultiArrayDimension {
                    label,
                    size,
                    stride,
                }
            }),
            0..3,
        ),
        any::<u32>(),
        f64s(),
    )
        .prop_map(|(dim, data_offset, data)| Float64MultiArray {
            layout: MultiArrayLayout { dim, data_offset },
            data,
        })
}

fn image() -> impl Strategy<Value = Image> {
    (
        header(),
        any::<(u32, u32, u8, u32)>(),
        "[a-z0-9]{0,8}",
        prop::collection::vec(any::<u8>(), 0..64),
    )
        .prop_map(
            |(header, (height, width, is_bigendian, step), encoding, data)| Image {
                header,
                height,
                width,
                encoding,
                is_bigendian,
                step,
                data,
            },
        )
}

fn compressed_image() -> impl Strategy<Value = CompressedImage> {
    (
        header(),
        "[a-z]{0,5}",
        prop::collection::vec(any::<u8>(), 0..64),
    )
        .prop_map(|(header, format, data)| CompressedImage {
            header,
            format,
            data,
        })
}

/// Bit patterns, so NaN payloads compare too.
fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Encodes, checks that decoding gives back the same bytes when re-encoded,
/// that the big-endian encoding decodes the same, and that every truncation fails.
fn check_wire<M: RosMessage + std::fmt::Debug>(msg: &M) -> Result<M, TestCaseError> {
    let bytes = encode(msg).unwrap();
    let back: M = decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(encode(&back).unwrap(), bytes.clone());
    let from_be: M = decode(&encode_be(msg)).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(encode(&from_be).unwrap(), bytes.clone());
    for cut in 0..bytes.len() {
        prop_assert!(decode::<M>(&bytes[..cut]).is_err(), "cut at {}", cut);
    }
    Ok(back)
}

proptest! {
    #[test]
    fn joint_states_round_trip(msg in joint_state()) {
        let back = check_wire(&msg)?;
        prop_assert_eq!(&back.header, &msg.header);
        prop_assert_eq!(&back.name, &msg.name);
        prop_assert_eq!(bits(&back.position), bits(&msg.position));
        prop_assert_eq!(bits(&back.velocity), bits(&msg.velocity));
        prop_assert_eq!(bits(&back.effort), bits(&msg.effort));
    }

    #[test]
    fn float_arrays_round_trip(msg in float_array()) {
        let back = check_wire(&msg)?;
        prop_assert_eq!(&back.layout, &msg.layout);
        prop_assert_eq!(bits(&back.data), bits(&msg.data));
    }

    #[test]
    fn images_round_trip(msg in image()) {
        prop_assert_eq!(check_wire(&msg)?, msg);
    }

    #[test]
    fn compressed_images_round_trip(msg in compressed_image()) {
        prop_assert_eq!(check_wire(&msg)?, msg);
    }

    #[test]
    fn small_messages_round_trip(data in any::<bool>(), text in ".{0,16}", t in time()) {
        prop_assert_eq!(check_wire(&Bool { data })?, Bool { data });
        let s = StringMsg { data: text };
        prop_assert_eq!(check_wire(&s)?, s);
        prop_assert_eq!(check_wire(&t)?, t);
    }

    #[test]
    fn arbitrary_bytes_never_panic(
        prefix in prop::sample::select(vec![vec![], vec![0u8, 1, 0, 0], vec![0u8, 0, 0, 0]]),
        tail in prop::collection::vec(any::<u8>(), 0..256),
    ) {
        let mut bytes = prefix;
        bytes.extend(tail);
        // Only that nothing panics or hangs: any result is allowed.
        let _ = decode::<Time>(&bytes);
        let _ = decode::<Header>(&bytes);
        let _ = decode::<JointState>(&bytes);
        let _ = decode::<MultiArrayDimension>(&bytes);
        let _ = decode::<MultiArrayLayout>(&bytes);
        let _ = decode::<Float64MultiArray>(&bytes);
        let _ = decode::<Image>(&bytes);
        let _ = decode::<CompressedImage>(&bytes);
        let _ = decode::<Bool>(&bytes);
        let _ = decode::<StringMsg>(&bytes);
    }

    #[test]
    fn corrupted_encodings_never_panic(
        msg in joint_state(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
    ) {
        // Valid structure with a few bytes overwritten reaches deeper than random bytes.
        let mut bytes = encode(&msg).unwrap();
        for (i, b) in flips {
            let i = i.index(bytes.len());
            bytes[i] = b;
        }
        let _ = decode::<JointState>(&bytes);
        let _ = decode::<Float64MultiArray>(&bytes);
        let _ = decode::<Image>(&bytes);
    }

    #[test]
    fn seconds_round_trip_to_the_nanosecond(s in -2.0e9f64..2.0e9) {
        let t = Time::from_secs_f64(s);
        prop_assert!(t.nanosec < 1_000_000_000);
        // f64 has ~0.24 us resolution near 2e9 s.
        prop_assert!((t.as_secs_f64() - s).abs() <= 1e-6, "{} -> {:?}", s, t);
    }

    #[test]
    fn nanoseconds_round_trip_exactly(ns in 0u64..(i32::MAX as u64 * 1_000_000_000)) {
        let t = Time::from_nanos(ns);
        prop_assert!(t.nanosec < 1_000_000_000);
        prop_assert_eq!(t.as_nanos(), ns);
    }
}
