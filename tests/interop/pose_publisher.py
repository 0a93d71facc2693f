"""A hand tracker on another machine, for tests/integration/interop_tracker.rs: a ROS 2
VIVE driver's geometry_msgs/msg/PoseStamped, serialised by rosbags and
published with eclipse-zenoh.

  pose_publisher.py burst ENDPOINT KEY N
      Connects to ENDPOINT, publishes N poses on KEY at 100 Hz (the
      controller moving 10 cm along -x and turning 15 deg about z), then
      one message that is not a PoseStamped, then the last pose again.
      Prints JSON: the poses sent, as [x, y, z, qx, qy, qz, qw].

  pose_publisher.py hand ENDPOINT KEY
      A demonstrator's hand: publishes a resting pose on KEY at 50 Hz; on a
      line `go` on stdin moves 8 cm along -x over one second and rests
      there; on `stop` (or the end of stdin) prints JSON, {"sent": count},
      and exits.
"""

import json
import math
import sys
import threading
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
PS = "geometry_msgs/msg/PoseStamped"


def pose(i, n):
    f = i / max(n - 1, 1)
    yaw = math.radians(15.0) * f
    return [1.2 - 0.1 * f, 0.3, 0.9, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def message(values, stamp):
    x, y, z, qx, qy, qz, qw = values
    sec = int(stamp)
    return T[PS](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int((stamp - sec) * 1e9)),
            frame_id="vive_world",
        ),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        ),
    )


def session(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return zenoh.open(conf)


def burst(endpoint, key, n):
    s = session(endpoint)
    pub = s.declare_publisher(key)
    # Let the route to the subscriber settle before the stream starts.
    time.sleep(2.0)
    sent = []
    for i in range(n):
        values = pose(i, n)
        pub.put(bytes(TS.serialize_cdr(message(values, time.time()), PS)))
        sent.append(values)
        time.sleep(0.01)
    pub.put(b"\x00\x01\x00\x00not a pose")
    time.sleep(0.05)
    pub.put(bytes(TS.serialize_cdr(message(sent[-1], time.time()), PS)))
    time.sleep(0.3)
    print(json.dumps({"sent": sent}))
    s.close()


def hand(endpoint, key):
    s = session(endpoint)
    pub = s.declare_publisher(key)
    state = {"go_at": None, "stop": False}

    def read_stdin():
        for line in sys.stdin:
            if line.strip() == "go":
                state["go_at"] = time.time()
            elif line.strip() == "stop":
                break
        state["stop"] = True

    threading.Thread(target=read_stdin, daemon=True).start()
    sent = 0
    while not state["stop"]:
        f = 0.0 if state["go_at"] is None else min((time.time() - state["go_at"]) / 1.0, 1.0)
        values = [1.2 - 0.08 * f, 0.3, 0.9, 0.0, 0.0, 0.0, 1.0]
        pub.put(bytes(TS.serialize_cdr(message(values, time.time()), PS)))
        sent += 1
        time.sleep(0.02)
    print(json.dumps({"sent": sent}))
    s.close()


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "burst":
        burst(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    elif mode == "hand":
        hand(sys.argv[2], sys.argv[3])
    else:
        sys.exit(f"unknown mode {mode}")
