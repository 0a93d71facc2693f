"""CDR interop with rosbags and mcap_ros2, for tests/integration/interop_cdr.rs.

  ros2_cdr.py serialize   prints JSON {"cases": [...]}: messages built and
                          CDR-serialised by rosbags (little and big endian),
                          with their fields as JSON.
  ros2_cdr.py decode      reads JSON [{"name", "type", "hex", "schema"}] on
                          stdin (kata's encodings) and prints, per case, the
                          fields rosbags decodes, rosbags' re-encoding, and
                          the fields mcap_ros2 decodes using kata's schema.

Fields are JSON the way serde_json writes kata's structs: objects in .msg
field order, byte arrays as lists of ints, NaN and infinities as null.
"""

import dataclasses
import json
import math
import sys

import numpy as np
from mcap_ros2._dynamic import generate_dynamic
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def fields(obj):
    """A message (rosbags dataclass or mcap_ros2 object) as plain JSON values."""
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return list(bytes(obj))
    if isinstance(obj, np.ndarray):
        return [fields(x) for x in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [fields(x) for x in obj]
    if dataclasses.is_dataclass(obj):
        return {
            f.name: fields(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not f.name.startswith("__")
        }
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return {name: fields(getattr(obj, name)) for name in slots}
    raise TypeError(f"cannot turn {type(obj)!r} into JSON")


def time(sec, nanosec):
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header(sec, nanosec, frame_id):
    return T["std_msgs/msg/Header"](stamp=time(sec, nanosec), frame_id=frame_id)


def f64(values):
    return np.array(values, dtype=np.float64)


def u8(values):
    return np.frombuffer(bytes(values), dtype=np.uint8)


def cases():
    js = T["sensor_msgs/msg/JointState"]
    dim = T["std_msgs/msg/MultiArrayDimension"]
    layout = T["std_msgs/msg/MultiArrayLayout"]
    f64a = T["std_msgs/msg/Float64MultiArray"]
    image = T["sensor_msgs/msg/Image"]
    cimage = T["sensor_msgs/msg/CompressedImage"]
    boolean = T["std_msgs/msg/Bool"]
    string = T["std_msgs/msg/String"]
    pose_stamped = T["geometry_msgs/msg/PoseStamped"]
    pose = T["geometry_msgs/msg/Pose"]
    point = T["geometry_msgs/msg/Point"]
    quaternion = T["geometry_msgs/msg/Quaternion"]
    big = [(i * 7 + 3) % 256 for i in range(96 * 96 * 3)]
    return [
        ("joint_state_arm", js(
            header=header(1_700_000_000, 123_456_789, "base_link"),
            name=["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper"],
            position=f64([0.0, -1.5707963267948966, 1.0e-300, 3.141592653589793, -0.0, 5e-324, 2.5]),
            velocity=f64([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]),
            effort=f64([]),
        )),
        ("joint_state_empty", js(header=header(0, 0, ""), name=[], position=f64([]),
                                 velocity=f64([]), effort=f64([]))),
        ("joint_state_non_ascii_frame", js(
            header=header(-2, 300_000_000, "カメラ_ü/frame"),
            name=["ä", "j"],
            position=f64([1.7976931348623157e308, -1.7976931348623157e308]),
            velocity=f64([]),
            effort=f64([-2.0, 1.0 / 3.0]),
        )),
        ("joint_state_non_finite", js(header=header(5, 6, "x"), name=["a", "b", "c"],
                                      position=f64([math.nan, math.inf, -math.inf]),
                                      velocity=f64([]), effort=f64([]))),
        ("float64_multi_array_dim", f64a(
            layout=layout(dim=[dim(label="joints", size=3, stride=3)], data_offset=0),
            data=f64([0.25, -0.5, 1.0]),
        )),
        ("float64_multi_array_2d", f64a(
            layout=layout(dim=[dim(label="rows", size=2, stride=6), dim(label="cols", size=3, stride=3)],
                          data_offset=1),
            data=f64([9.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        )),
        ("float64_multi_array_plain", f64a(layout=layout(dim=[], data_offset=0), data=f64([1.0, 2.0]))),
        ("image_rgb8_96", image(header=header(10, 20, "camera"), height=96, width=96, encoding="rgb8",
                                is_bigendian=0, step=288, data=u8(big))),
        ("image_mono16_odd", image(header=header(1, 2, "depth_ö"), height=1, width=3, encoding="mono16",
                                   is_bigendian=1, step=6, data=u8([1, 2, 3, 4, 5, 6]))),
        ("image_empty", image(header=header(0, 0, ""), height=0, width=0, encoding="",
                              is_bigendian=0, step=0, data=u8([]))),
        ("compressed_image", cimage(header=header(3, 4, "wrist_cam"), format="jpeg",
                                    data=u8([0xFF, 0xD8, 0xFF, 0xE0, 0, 16, 0x4A, 0xFF, 0xD9]))),
        ("bool_true", boolean(data=True)),
        ("bool_false", boolean(data=False)),
        ("string_status", string(data="estop: 停止 ✓")),
        ("string_empty", string(data="")),
        ("header_alone", header(7, 999_999_999, "wörld")),
        ("pose_stamped_controller", pose_stamped(
            header=header(1_700_000_002, 11_000_000, "vive_world"),
            pose=pose(position=point(x=0.412, y=-1.25, z=1.0e-9),
                      orientation=quaternion(x=0.1825741858, y=0.3651483717, z=0.5477225575, w=0.7302967433)),
        )),
        ("pose_stamped_identity", pose_stamped(
            header=header(0, 0, ""),
            pose=pose(position=point(x=0.0, y=0.0, z=0.0), orientation=quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        )),
    ]


def serialize():
    out = []
    for name, msg in cases():
        typename = msg.__msgtype__
        out.append({
            "name": name,
            "type": typename,
            "le": bytes(TS.serialize_cdr(msg, typename, little_endian=True)).hex(),
            "be": bytes(TS.serialize_cdr(msg, typename, little_endian=False)).hex(),
            "fields": fields(msg),
        })
    json.dump({"cases": out}, sys.stdout)


def decode():
    out = []
    for case in json.load(sys.stdin):
        raw = bytes.fromhex(case["hex"])
        msg = TS.deserialize_cdr(raw, case["type"])
        dynamic = generate_dynamic(case["type"], case["schema"])[case["type"]](raw)
        out.append({
            "name": case["name"],
            "rosbags": fields(msg),
            "reencoded": bytes(TS.serialize_cdr(msg, case["type"], little_endian=True)).hex(),
            "mcap": fields(dynamic),
        })
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    {"serialize": serialize, "decode": decode}[sys.argv[1]]()
