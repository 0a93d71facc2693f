"""Zenoh interop with eclipse-zenoh and rosbags, for tests/integration/interop_zenoh.rs.

  zenoh_peer.py station ENDPOINT ROBOT
      Plays a ROS 2 station against `kata sim tendon serve`: connects to
      ENDPOINT, receives JointState messages on ROBOT/joint_states and
      ROBOT/muscle_states, checks that rosbags decodes them and re-encodes
      them to the same bytes, then commands the robot with Float64MultiArray
      messages serialised by rosbags and reads the robot's status. Prints JSON.

  zenoh_peer.py robot ENDPOINT ROBOT
      Plays a ROS 2 robot for kata's ZenohLink: listens on ENDPOINT, declares
      ROBOT/alive, publishes rosbags-serialised JointStates (theta = -0.5 rad,
      tensions 10, 20, 30 N) until a command arrives, checks the command's
      bytes the same way, prints it as JSON and exits.
"""

import json
import sys
import threading
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
JS = "sensor_msgs/msg/JointState"
F64A = "std_msgs/msg/Float64MultiArray"
STRING = "std_msgs/msg/String"


def session(endpoint, listen):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    key = "listen/endpoints" if listen else "connect/endpoints"
    conf.insert_json5(key, json.dumps([endpoint]))
    return zenoh.open(conf)


def roundtrip(payload, typename):
    """Decode with rosbags; True if rosbags re-encodes to the same bytes."""
    msg = TS.deserialize_cdr(payload, typename)
    return msg, bytes(TS.serialize_cdr(msg, typename)) == payload


def station(endpoint, robot):
    s = session(endpoint, listen=False)
    got = {"joint_states": [], "muscle_states": []}
    identical = {"joint_states": True, "muscle_states": True}
    status = []
    lock = threading.Lock()

    def on_state(topic):
        def cb(sample):
            payload = bytes(sample.payload.to_bytes())
            msg, same = roundtrip(payload, JS)
            with lock:
                identical[topic] = identical[topic] and same
                got[topic].append(
                    {
                        "stamp": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                        "name": list(msg.name),
                        "position": msg.position.tolist(),
                        "effort": msg.effort.tolist(),
                    }
                )

        return cb

    def on_status(sample):
        msg, _ = roundtrip(bytes(sample.payload.to_bytes()), STRING)
        with lock:
            status.append(json.loads(msg.data))

    subs = [
        s.declare_subscriber(f"{robot}/joint_states", on_state("joint_states")),
        s.declare_subscriber(f"{robot}/muscle_states", on_state("muscle_states")),
        s.declare_subscriber(f"{robot}/status", on_status),
    ]
    pub = s.declare_publisher(f"{robot}/muscle_controller/commands")
    deadline = time.time() + 20
    while time.time() < deadline:
        with lock:
            if min(len(v) for v in got.values()) >= 5:
                break
        time.sleep(0.05)
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    command = T[F64A](layout=layout, data=np.array([0.31, 0.29, 0.30]))
    data = bytes(TS.serialize_cdr(command, F64A))
    held = None
    deadline = time.time() + 20
    while time.time() < deadline:
        pub.put(data)
        time.sleep(0.05)
        with lock:
            if status and status[-1]["held_command"] == [0.31, 0.29, 0.30]:
                held = status[-1]
                break
    with lock:
        print(
            json.dumps(
                {
                    "received": {k: len(v) for k, v in got.items()},
                    "identical_reencoding": identical,
                    "first": {k: v[0] if v else None for k, v in got.items()},
                    "status_after_command": held,
                }
            )
        )
    del subs
    s.close()


def robot(endpoint, robot):
    s = session(endpoint, listen=True)
    token = s.liveliness().declare_token(f"{robot}/alive")
    received = []
    done = threading.Event()

    def on_command(sample):
        payload = bytes(sample.payload.to_bytes())
        msg, same = roundtrip(payload, F64A)
        received.append({"data": msg.data.tolist(), "identical_reencoding": same, "hex": payload.hex()})
        done.set()

    sub = s.declare_subscriber(f"{robot}/muscle_controller/commands", on_command)
    joints = s.declare_publisher(f"{robot}/joint_states")
    muscles = s.declare_publisher(f"{robot}/muscle_states")
    k = 0
    deadline = time.time() + 30
    while not done.is_set() and time.time() < deadline:
        k += 1
        hdr = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=500_000_000), frame_id="base"
        )
        empty = np.array([], dtype=np.float64)
        js = T[JS](header=hdr, name=["theta"], position=np.array([-0.5]), velocity=empty, effort=empty)
        ms = T[JS](
            header=hdr,
            name=["muscle2", "muscle0", "muscle1"],
            position=np.array([0.29, 0.31, 0.30]),
            velocity=empty,
            effort=np.array([30.0, 10.0, 20.0]),
        )
        joints.put(bytes(TS.serialize_cdr(js, JS)))
        muscles.put(bytes(TS.serialize_cdr(ms, JS)))
        time.sleep(0.05)
    print(json.dumps({"commands": received[:1]}))
    del sub, token
    s.close()


if __name__ == "__main__":
    {"station": station, "robot": robot}[sys.argv[1]](sys.argv[2], sys.argv[3])
