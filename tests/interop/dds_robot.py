"""A ROS 2 robot as a real DDS participant (Eclipse Cyclone DDS, the
`cyclonedds` package), for tests/integration/interop_ros2dds.rs. Its topics and types are
named exactly as rmw_cyclonedds names them: ROS topic `/joint_states` is DDS
topic `rt/joint_states` of type `sensor_msgs::msg::dds_::JointState_`.

  dds_robot.py publish DOMAIN RATE_HZ SECONDS
      Publishes a tendon-arm robot's `joint_states` (theta) and
      `muscle_states` (three tensions) at RATE_HZ for SECONDS, with values
      that change every message, and listens to
      `muscle_controller/commands` (std_msgs/Float64MultiArray). Prints JSON:
      every theta sent, and every command received with its arrival time.

  dds_robot.py relay DOMAIN ENDPOINT ROBOT
      Puts kata's simulated tendon arm (`kata sim tendon serve`, listening on
      zenoh ENDPOINT, a zenoh network of its own) on the DDS side: its
      JointStates are written to DDS and the Float64MultiArray commands read
      from DDS are given to it, every message decoded and re-encoded by
      cyclonedds. Runs until its standard input closes, then prints JSON:
      every command received from DDS with its arrival time, and counts.

  dds_robot.py bench dds DOMAIN RATE_HZ SECONDS
  dds_robot.py bench zenoh ENDPOINT RATE_HZ SECONDS
      The robot side of `kata bench link` (whose `--echo` process answers
      each `kata-bench/joint_states` with a `kata-bench/commands` carrying
      the state's stamp), through DDS and the bridge (namespace
      `/kata-bench`) or straight over zenoh: publishes 8-joint JointStates
      at RATE_HZ for SECONDS after a warm-up and prints JSON with the
      state-to-command round trip [us] (p50, p99, max) and the drops.

The environment's CYCLONEDDS_URI (set by the test) keeps discovery on
127.0.0.1.
"""

import json
import sys
import threading
import time
from dataclasses import dataclass

from cyclonedds.core import Listener, Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class MultiArrayDimension(
    IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"
):
    label: str
    size: uint32
    stride: uint32


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension]
    data_offset: uint32


@dataclass
class Float64MultiArray(
    IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"
):
    layout: MultiArrayLayout
    data: sequence[float64]


@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16]


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str
    node_name: str
    reader_gid_seq: sequence[Gid]
    writer_gid_seq: sequence[Gid]


@dataclass
class ParticipantEntitiesInfo(
    IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]


# What every rmw_cyclonedds participant publishes on `ros_discovery_info`
# (ROS 2 Iron and later: 16-byte GIDs): which of its readers and writers
# belong to which node. zenoh-bridge-ros2dds routes only those.
DISCOVERY_QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)


def gid(entity):
    return Gid(list(entity.guid.bytes))


def announce(dp, node, readers, writers):
    """Publish the participant's node on `ros_discovery_info`, as rmw does."""
    topic = Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo)
    writer = DataWriter(dp, topic, DISCOVERY_QOS)
    info = NodeEntitiesInfo(
        "/", node, [gid(r) for r in readers], [gid(w) for w in writers]
    )
    writer.write(ParticipantEntitiesInfo(gid(dp), [info]))
    return writer


# rmw's default QoS for topics: reliable, volatile, keep last 10.
QOS = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
)


def stamp(t):
    sec = int(t)
    return Header(Time(sec, int((t - sec) * 1e9)), "")


class Robot:
    """The participant with the tendon arm's topics."""

    def __init__(self, domain, on_command=None):
        self.dp = DomainParticipant(int(domain))
        self.js = DataWriter(self.dp, Topic(self.dp, "rt/joint_states", JointState), QOS)
        self.ms = DataWriter(self.dp, Topic(self.dp, "rt/muscle_states", JointState), QOS)
        self.commands = []
        self.lock = threading.Lock()
        robot = self

        class OnCommand(Listener):
            def on_data_available(self, reader):
                now = time.time()
                for msg in reader.take(N=100):
                    if on_command is not None:
                        on_command(msg)
                    with robot.lock:
                        robot.commands.append({"t": now, "data": list(msg.data)})

        topic = Topic(self.dp, "rt/muscle_controller/commands", Float64MultiArray)
        self.reader = DataReader(self.dp, topic, QOS, listener=OnCommand())
        self.discovery = announce(self.dp, "dds_robot", [self.reader], [self.js, self.ms])

    def taken(self):
        with self.lock:
            return list(self.commands)


def publish(domain, rate_hz, seconds):
    robot = Robot(domain)
    period = 1.0 / float(rate_hz)
    sent = []
    start = time.time()
    i = 0
    while time.time() - start < float(seconds):
        theta = -0.5 + 0.001 * i + 1e-9 * (i % 7)
        t = time.time()
        robot.js.write(JointState(stamp(t), ["theta"], [theta], [0.01 * i], [0.0]))
        tensions = [10.0 + i, 20.0 + i, 30.0 + i]
        robot.ms.write(
            JointState(
                stamp(t),
                ["muscle0", "muscle1", "muscle2"],
                [0.30, 0.30, 0.30],
                [0.0, 0.0, 0.0],
                tensions,
            )
        )
        sent.append(theta)
        i += 1
        time.sleep(max(0.0, start + i * period - time.time()))
    print(json.dumps({"sent_theta": sent, "commands": robot.taken()}))


def relay(domain, endpoint, name):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    z = zenoh.open(conf)
    pub = z.declare_publisher(f"{name}/muscle_controller/commands")
    # Each command read from DDS goes on to the simulator at once, re-encoded.
    robot = Robot(domain, on_command=lambda msg: pub.put(msg.serialize()))
    counts = {"joint_states": 0, "muscle_states": 0, "commands": 0}
    lock = threading.Lock()

    def to_dds(topic, writer):
        def cb(sample):
            msg = JointState.deserialize(bytes(sample.payload.to_bytes()))
            writer.write(msg)
            with lock:
                counts[topic] += 1

        return cb

    subs = [
        z.declare_subscriber(f"{name}/joint_states", to_dds("joint_states", robot.js)),
        z.declare_subscriber(f"{name}/muscle_states", to_dds("muscle_states", robot.ms)),
    ]
    sys.stdin.read()
    counts["commands"] = len(robot.taken())
    for s in subs:
        s.undeclare()
    z.close()
    print(json.dumps({"counts": counts, "commands": robot.taken()}))


def percentiles(xs):
    xs = sorted(xs)
    if not xs:
        return None
    at = lambda q: xs[min(len(xs) - 1, int(q * len(xs)))]
    return {"p50": at(0.5), "p99": at(0.99), "max": xs[-1], "n": len(xs)}


def bench(transport, where, rate_hz, seconds):
    rate_hz, seconds = float(rate_hz), float(seconds)
    epoch = time.monotonic_ns()
    rtts, lock = [], threading.Lock()
    answered = [0]

    def on_answer(data):
        now = time.monotonic_ns() - epoch
        if data:
            with lock:
                answered[0] += 1
                rtts.append((now - data[0]) / 1e3)

    names = [f"joint{i}" for i in range(8)]

    def state(k):
        ns = time.monotonic_ns() - epoch
        return JointState(
            Header(Time(ns // 1_000_000_000, ns % 1_000_000_000), ""),
            names,
            [float(k + i) for i in range(8)],
            [0.0] * 8,
            [0.0] * 8,
        )

    if transport == "dds":
        dp = DomainParticipant(int(where))
        writer = DataWriter(dp, Topic(dp, "rt/joint_states", JointState), QOS)

        class OnAnswer(Listener):
            def on_data_available(self, reader):
                for msg in reader.take(N=100):
                    on_answer(list(msg.data))

        reader = DataReader(
            dp, Topic(dp, "rt/commands", Float64MultiArray), QOS, listener=OnAnswer()
        )
        discovery = announce(dp, "dds_bench", [reader], [writer])
        send = writer.write
    else:
        import zenoh

        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints", json.dumps([where]))
        z = zenoh.open(conf)
        pub = z.declare_publisher("kata-bench/joint_states", express=True)
        sub = z.declare_subscriber(
            "kata-bench/commands",
            lambda s: on_answer(
                list(Float64MultiArray.deserialize(bytes(s.payload.to_bytes())).data)
            ),
        )
        send = lambda m: pub.put(m.serialize())
    deadline = time.time() + 30
    while answered[0] == 0:
        if time.time() > deadline:
            sys.exit("no answer from `kata bench link --echo` within 30 s")
        send(state(0))
        time.sleep(0.01)
    time.sleep(0.5)
    with lock:
        rtts.clear()
        answered[0] = 0
    n = int(round(rate_hz * seconds))
    period_ns = int(1e9 / rate_hz)
    start = time.monotonic_ns()
    for k in range(n):
        due = start + k * period_ns
        while True:
            left = due - time.monotonic_ns()
            if left <= 0:
                break
            if left > 300_000:
                time.sleep((left - 200_000) / 1e9)
        send(state(k))
    time.sleep(0.5)
    with lock:
        got, rt = answered[0], list(rtts)
    print(
        json.dumps(
            {
                "transport": "py-" + transport,
                "rate_hz": rate_hz,
                "sent": n,
                "answered": got,
                "dropped": max(0, n - got),
                "round_trip_us": percentiles(rt),
            }
        )
    )


if __name__ == "__main__":
    mode, args = sys.argv[1], sys.argv[2:]
    if mode == "publish":
        publish(*args)
    elif mode == "relay":
        relay(*args)
    elif mode == "bench":
        bench(*args)
    else:
        sys.exit(f"unknown mode {mode!r}")
