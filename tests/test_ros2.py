"""ROS 2 over DDS (loopback only, see conftest): wire format, the DDS blocks, the safety gate."""

import math
import os
import re
import time

import numpy as np
import pytest
from conftest import Q_HOME, make_block

from plateflow.blocks.control.kinematics import UR_JOINTS
from plateflow.blocks.ros2 import dds
from plateflow.blocks.ros2.messages import message, rosbags_typestore


def make(type_name, dt=0.002, **params):
    return make_block(type_name, type_name, dt, **params)


def wait_for(cond, timeout=30.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        time.sleep(0.01)
    return False


# --- the wire ------------------------------------------------------------------------------
def _pair(msg_name, fields):
    """The same message built for Cyclone DDS and for rosbags, nested types by name."""
    ts = rosbags_typestore()

    def build(kind, name, values):
        cls = message(name) if kind == "dds" else ts.types[name]
        _, defs = ts.fielddefs[name]
        out = {}
        for f, (node, arg) in defs:
            v = values[f]
            if node.name == "NAME":
                v = build(kind, arg, v)
            elif node.name == "SEQUENCE" and arg[0][0].name == "NAME":
                v = [build(kind, arg[0][1], x) for x in v]
            elif kind == "rosbags" and node.name == "SEQUENCE" and arg[0][1][0] != "string":
                v = np.array(v, dtype=arg[0][1][0])
            out[f] = v
        return cls(**out)

    return build("dds", msg_name, fields), build("rosbags", msg_name, fields)


STAMP = {"sec": 1765600000, "nanosec": 123456789}
MESSAGES = {
    "sensor_msgs/msg/JointState": {"header": {"stamp": STAMP, "frame_id": "base"}, "name": list(UR_JOINTS),
                                   "position": [0.1, -1.5, 1.4, -1.6, 1.57, 0.02],
                                   "velocity": [0.0, 0.1, -0.2, 0.3, 0.0, 1e-9], "effort": []},
    "geometry_msgs/msg/PointStamped": {"header": {"stamp": STAMP, "frame_id": "plate"},
                                       "point": {"x": 0.0123, "y": -0.04, "z": 0.0}},
    "trajectory_msgs/msg/JointTrajectory": {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "joint_names": list(UR_JOINTS),
        "points": [{"positions": list(Q_HOME), "velocities": [0.0] * 6, "accelerations": [], "effort": [],
                    "time_from_start": {"sec": 0, "nanosec": 33333333}}]},
    "ur_dashboard_msgs/msg/SafetyMode": {"mode": 3},
    "ur_dashboard_msgs/msg/RobotMode": {"mode": -1},
    "std_msgs/msg/Bool": {"data": True},
    "std_msgs/msg/Float64MultiArray": {"layout": {"dim": [{"label": "joints", "size": 6, "stride": 6}],
                                                  "data_offset": 0}, "data": list(Q_HOME)},
}


@pytest.mark.parametrize("name", list(MESSAGES))
def test_wire_bytes_equal_rosbags_cdr(name):
    ours, theirs = _pair(name, MESSAGES[name])
    wire = ours.serialize(use_version_2=False)  # what a writer with our QoS puts on the wire
    assert wire == bytes(rosbags_typestore().serialize_cdr(theirs, name))
    assert wire[:4] == b"\x00\x01\x00\x00"  # CDR little endian: classic CDR (XCDR1)
    assert type(ours).__idl_typename__ == name.replace("/msg/", "::msg::dds_::").replace("/", "::") + "_"


def test_writers_and_readers_ask_for_classic_cdr_and_the_ros_topic_names():
    w = dds.writer("/plateflow_test/wire", "std_msgs/msg/Float64MultiArray")
    rep = w.get_qos()[dds.Policy.DataRepresentation]
    assert rep.use_cdrv0_representation and not rep.use_xcdrv2_representation
    assert w.topic.name == "rt/plateflow_test/wire" and dds.dds_topic_name("/joint_states") == "rt/joint_states"


# --- the DDS blocks, in one process over loopback -------------------------------------------
def test_joint_states_matched_by_name_and_bad_samples_rejected():
    pub = make("ros2_joint_states_pub", topic="/t1/joint_states", rotate=4)  # the driver's order is not fixed
    src = make("ros2_joint_states", topic="/t1/joint_states")
    pub.activate(), src.activate()
    q = np.array(Q_HOME) + np.array([0.01, 0.02, 0.03, 0.04, 0.05, 0.06])
    assert src.output()[2] == np.inf  # nothing yet: age infinite
    assert wait_for(lambda: (pub.output(q, np.ones(6), 0.0), src.output()[2] < 1.0)[1])
    got, qd, age = src.output()
    np.testing.assert_array_equal(got, q)  # in UR order again, whatever order it came in
    np.testing.assert_array_equal(qd, np.ones(6))
    # a joint missing, then a NaN: rejected, q holds, age grows
    w = dds.writer("/t1/joint_states", "sensor_msgs/msg/JointState", dds.STATE_QOS)
    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    header = H(stamp=T(sec=0, nanosec=0), frame_id="")
    missing = JS(header=header, name=list(UR_JOINTS[:5]), position=[0.0] * 5, velocity=[], effort=[])
    nan = JS(header=header, name=list(UR_JOINTS), position=[float("nan")] * 6, velocity=[], effort=[])
    assert wait_for(lambda: (w.write(missing), src.output(), src.rejected >= 1)[2])  # the new writer matches first
    before = src.rejected
    assert wait_for(lambda: (w.write(nan), src.output(), src.rejected > before)[2])
    time.sleep(0.05)
    got, _, age = src.output()
    np.testing.assert_array_equal(got, q)
    assert age >= 0.05


def test_ball_source_counts_valid_points_only():
    pub = make("ros2_ball_pub", topic="/t2/ball")
    src = make("ros2_ball", topic="/t2/ball")
    pub.activate(), src.activate()
    assert wait_for(lambda: (pub.output(np.array([0.01, -0.02]), float(pub.seen + 1), 0.0), src.output()[1] > 0)[1])
    meas, seq, age = src.output()
    np.testing.assert_array_equal(meas, [0.01, -0.02])
    assert age < 1.0
    pub.output(np.array([np.nan, 0.0]), pub.seen + 1, 0.0)  # garbage from the tracker
    assert wait_for(lambda: (src.output(), src.rejected >= 1)[1])
    np.testing.assert_array_equal(src.output()[0], [0.01, -0.02])


def test_ball_state_source_takes_four_finite_values_only():
    src = make("ros2_ball_state", topic="/t2/state")
    src.activate()
    w = dds.writer("/t2/state", "std_msgs/msg/Float64MultiArray", dds.STATE_QOS)
    M, layout = message("std_msgs/msg/Float64MultiArray"), message("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0)
    good = M(layout=layout, data=[0.01, 0.02, -0.1, 0.2])
    assert wait_for(lambda: (w.write(good), src.output()[1] < 1.0)[1])
    np.testing.assert_array_equal(src.output()[0], [0.01, 0.02, -0.1, 0.2])
    for bad in ([0.0, 0.0, 0.0], [0.0, float("inf"), 0.0, 0.0]):
        n = src.rejected
        assert wait_for(lambda: (w.write(M(layout=layout, data=bad)), src.output(), src.rejected > n)[2])
    np.testing.assert_array_equal(src.output()[0], [0.01, 0.02, -0.1, 0.2])


@pytest.mark.parametrize("kind", ["trajectory", "forward"])
def test_command_sink_messages_read_back_by_the_emulator_side(kind):
    sink = make("ros2_joint_command", dt=1 / 30, kind=kind, topic=f"/t3/{kind}", velocities=True)
    back = make("ros2_joint_command_source", kind=kind, topic=f"/t3/{kind}")
    sink.activate(), back.activate()
    raw = dds.reader(f"/t3/{kind}", "trajectory_msgs/msg/JointTrajectory" if kind == "trajectory"
                     else "std_msgs/msg/Float64MultiArray", dds.COMMAND_QOS)
    q = np.array(Q_HOME) + 0.01
    assert wait_for(lambda: dds.publishers(raw) >= 1 and dds.publishers(back._reader) >= 1)  # discovery, not a sleep
    assert wait_for(lambda: sink.output() == 1.0)  # ready: its writer matched the readers
    sink.update(np.array(Q_HOME), 1.0)
    sink.update(q, 1.0)
    sink.update(q + np.nan, 1.0)  # never published
    sink.update(q + 1.0, 0.0)  # send = 0: not published
    assert wait_for(lambda: np.allclose(back.output()[0], q))
    msgs = raw.take(10)
    assert msgs and sink.sent == 2
    if kind == "trajectory":
        m = msgs[-1]
        assert list(m.joint_names) == list(UR_JOINTS) and len(m.points) == 1
        p = m.points[0]
        assert (p.time_from_start.sec, p.time_from_start.nanosec) == (0, 33333333)  # one 30 Hz period
        np.testing.assert_allclose(p.velocities, 0.01 * 30)  # (q - previous) / look-ahead
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (0, 0)  # now, for the driver
    else:
        np.testing.assert_array_equal(msgs[-1].data, q)
    sink.deactivate()  # the end of a run is the gate's to handle (on_exit): the sink sends nothing more
    assert sink.sent == 2 and back.output()[1] >= 1
    assert sink.output() == 0.0  # closed: not ready


def test_a_command_sink_with_no_reader_is_not_ready():
    sink = make("ros2_joint_command", dt=1 / 30, topic="/t3/nobody_listens")
    assert sink.output() == 0.0  # before activate
    sink.activate()
    assert sink.output() == 0.0
    sink.update(np.array(Q_HOME), 1.0)  # the gate would not send; the sink writes into the void if told
    sink.deactivate()




def test_joint_state_timeout_counts_from_the_earliest_arrival_and_fires_within_one_tick():
    """A driver publishes at 500 Hz, then stops at t_stop; the source and the gate tick at 30 Hz.
    The first tick that holds comes within one tick of t_stop + joint_timeout - hold_margin (the
    gate decides that much early, for its compute and the send): never later, and at most one
    tick earlier, since the age counts from the earliest the last sample can have arrived (the
    take before the one that took it). Measured from the tick that took the last sample
    instead, it came up to two ticks late."""
    import threading

    period, timeout = 1 / 30, 0.1
    src = make("ros2_joint_states", dt=period, topic="/t4/joint_states")
    gate = make("safety_gate", dt=period, joint_timeout=timeout)
    margin = gate.hold_margin
    src.activate()
    w = dds.writer("/t4/joint_states", "sensor_msgs/msg/JointState", dds.STATE_QOS)
    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    q = np.array(Q_HOME)
    stopped = threading.Event()
    t_stop = []

    def driver():
        k = 0
        while not stopped.is_set():
            now = time.time()
            w.write(JS(header=H(stamp=T(sec=int(now), nanosec=int((now % 1) * 1e9)), frame_id=""),
                       name=list(UR_JOINTS), position=q.tolist(), velocity=[0.0] * 6, effort=[]))
            k += 1
            if k == 400:  # 0.8 s of joint states, then silence
                t_stop.append(time.monotonic())
                return
            time.sleep(0.002)

    thread = threading.Thread(target=driver)
    assert wait_for(lambda: dds.publishers(src._reader) >= 1)
    thread.start()
    t_hold = None
    next_tick = time.monotonic()
    try:
        while time.monotonic() < next_tick + 5.0 and t_hold is None:
            got_q, _, age = src.output()
            _, _, mode, *_ = gate.output(got_q, got_q, age, 0.0, 7.0, 1.0, 1.0, 1.0)
            if t_stop and mode == 2.0 and age > timeout - margin:
                t_hold = time.monotonic()
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
    finally:
        stopped.set()
        thread.join()
    assert t_hold is not None
    assert timeout - margin - period - 0.01 <= t_hold - t_stop[0] <= timeout - margin + period + 0.01


def test_a_joint_state_s_age_is_never_less_than_since_it_was_written_and_at_most_a_tick_more():
    """A driver writes every 47 ms, each sample's first position its index; the source ticks at
    30 Hz, so a sample waits in the reader for up to a tick before it is taken. At every tick the
    age reported is at least the time since the sample it holds was written (its arrival is
    later; loopback delivers within `slack`) and at most one tick more (the time since the take
    before, a period or more where this loop runs late): the age counts from the
    earliest the sample can have arrived (dds.Arrivals). Ages stamped at the take instead come
    out up to a tick short and fail the first bound. The write is bracketed by the clock before
    and after it: on a loaded machine the driver's thread can wait for the GIL or a core between
    reading the clock and writing (14 ms once), which is no fault of the source's."""
    import threading

    period, slack = 1 / 30, 0.005
    src = make("ros2_joint_states", dt=period, topic="/t5/joint_states", plausible_speed=1e6)
    created = time.monotonic()  # before the reader is: the earliest the first take's sample can be from
    src.activate()
    w = dds.writer("/t5/joint_states", "sensor_msgs/msg/JointState", dds.STATE_QOS)
    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    written, stopped = {}, threading.Event()

    def driver():
        k = 0
        while not stopped.is_set():
            q = list(Q_HOME)
            q[0] = float(k)
            before = time.monotonic()
            w.write(JS(header=H(stamp=T(sec=0, nanosec=0), frame_id=""), name=list(UR_JOINTS), position=q,
                       velocity=[0.0] * 6, effort=[]))
            written[k] = (before, time.monotonic())
            k += 1
            time.sleep(0.047)

    assert wait_for(lambda: dds.publishers(src._reader) >= 1)
    thread = threading.Thread(target=driver)
    thread.start()
    checked = 0
    try:
        next_tick, previous, gap = time.monotonic(), created, {}
        for _ in range(60):
            start = time.monotonic()
            q, _, age = src.output()
            now = time.monotonic()
            k = int(q[0])
            if k in written and src.received:
                since_begun, since_done = now - written[k][0], now - written[k][1]
                tick = gap.setdefault(k, start - previous)  # before the take that got it: a period, or more if late
                assert since_done - slack <= age <= since_begun + tick + slack, (k, age, since_begun, since_done, tick)
                checked += 1
            previous = start
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
    finally:
        stopped.set()
        thread.join()
        dds.close(w)
        src.deactivate()
    assert checked > 50


# --- fixed-layout CDR on the DDS path -----------------------------------------------------------
def test_the_trajectory_and_array_encoders_write_the_binding_s_own_bytes():
    """What CommandSink and the emulated driver write (fastmsg's encoders) is byte for byte what
    cyclonedds-python serialises for the same message: a trajectory with velocities and without,
    the forward array, and a JointState in the driver's rotated order with its stamp."""
    from plateflow.blocks.ros2.fastmsg import ArrayEncoder, JointStateEncoder, TrajectoryEncoder

    M = message
    rng = np.random.default_rng(3)
    enc = TrajectoryEncoder(list(UR_JOINTS))
    for speeds in (None, rng.normal(size=6)):
        q = rng.normal(size=6)
        point = M("trajectory_msgs/msg/JointTrajectoryPoint")(
            positions=q.tolist(), velocities=[] if speeds is None else speeds.tolist(), accelerations=[], effort=[],
            time_from_start=M("builtin_interfaces/msg/Duration")(sec=0, nanosec=33333333))
        header = M("std_msgs/msg/Header")(stamp=M("builtin_interfaces/msg/Time")(sec=0, nanosec=0), frame_id="")
        theirs = M("trajectory_msgs/msg/JointTrajectory")(header=header, joint_names=list(UR_JOINTS), points=[point])
        assert enc(q, 0.033333333, speeds) == theirs.serialize(use_version_2=False)
    data = rng.normal(size=6)
    layout = M("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0)
    assert ArrayEncoder(6)(data) == M("std_msgs/msg/Float64MultiArray")(layout=layout, data=data.tolist()).serialize(
        use_version_2=False)
    names = list(UR_JOINTS[2:] + UR_JOINTS[:2])
    q, qd = rng.normal(size=6).tolist(), rng.normal(size=6).tolist()
    stamp = M("builtin_interfaces/msg/Time")(sec=1_797_000_123, nanosec=456_789_012)
    theirs = M("sensor_msgs/msg/JointState")(header=M("std_msgs/msg/Header")(stamp=stamp, frame_id=""), name=names,
                                             position=q, velocity=qd, effort=[])
    assert JointStateEncoder(names)(q, qd, 1_797_000_123_456_789_012) == theirs.serialize(use_version_2=False)


def test_the_joint_state_decoder_learns_the_driver_s_layout_and_falls_back_on_another():
    """Decoder: the first sample through the binding, the next ones of the same layout by
    offsets, equal to the binding's decoding (names in the driver's order, stamps, NaN kept);
    a sample of another layout (a joint named twice) goes the binding's way, whole. The example
    each decoder learns from when it is made (the first-use costs, before a run's first tick)
    leaves no layout behind."""
    from plateflow.blocks.ros2.fastmsg import Decoder

    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    names = list(UR_JOINTS[3:] + UR_JOINTS[:3])
    for msgtype in ("sensor_msgs/msg/JointState", "geometry_msgs/msg/PointStamped"):
        made = Decoder(msgtype, message(msgtype))
        assert made._layouts == {} and made._count == 0
    decode = Decoder("sensor_msgs/msg/JointState", JS)
    rng = np.random.default_rng(4)
    for i in range(4):
        pos, vel = rng.normal(size=6), rng.normal(size=6)
        pos[2] = np.nan if i == 3 else pos[2]
        m = JS(header=H(stamp=T(sec=1000 + i, nanosec=7 * i), frame_id="base"), name=names, position=pos.tolist(),
               velocity=vel.tolist(), effort=[])
        got = decode(m.serialize(use_version_2=False))
        assert (type(got) is JS) == (i == 0)  # the first one learns the layout
        assert list(got.name) == names and got.header.frame_id == "base"
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1000 + i, 7 * i)
        np.testing.assert_array_equal(np.asarray(got.position), pos)
        np.testing.assert_array_equal(np.asarray(got.velocity), vel)
        assert len(got.effort) == 0
    twice = JS(header=H(stamp=T(sec=1, nanosec=0), frame_id="base"), name=names[:5] + [names[0]],
               position=[0.0] * 6, velocity=[0.0] * 6, effort=[])
    got = decode(twice.serialize(use_version_2=False))
    assert type(got) is JS and list(got.name) == names[:5] + [names[0]]


def _judged_both_ways(monkeypatch, block_type: str, dt: float, msgtype: str, raws: list, rng, by_numbers: list):
    """Two source blocks of block_type fed the same raw samples, in takes of one to three (arrival
    dt later a sample): `fast` decodes by a fastmsg.Decoder (by its numbers a sample of a layout
    it learnt; by_numbers[0] counts those), `ref` by cyclonedds-python's own deserialiser. After
    each take: (samples taken so far, fast, ref, fast's outputs, ref's outputs)."""
    from types import SimpleNamespace

    from plateflow.blocks.ros2.fastmsg import Decoder

    class Binding:  # the reference: every sample deserialised by the binding, then judged
        numbers = staticmethod(lambda raw: None)
        __call__ = staticmethod(message(msgtype).deserialize)

    fast, ref = make(block_type, dt), make(block_type, dt)
    fast._decode, ref._decode = Decoder(msgtype, message(msgtype)), Binding()
    numbers = fast._decode.numbers
    fast._decode.numbers = lambda raw: (got := numbers(raw)) and by_numbers.__setitem__(0, by_numbers[0] + 1) or got
    take, arrived, k = [], [1000.0], 0
    for b in (fast, ref):
        b._reader = "a reader"
        b._arrivals = SimpleNamespace(taken=lambda: arrived[0])
    monkeypatch.setattr(dds, "take_raw", lambda block, reader, n=16: take)
    while k < len(raws):
        n = int(rng.integers(1, 4))
        take[:] = raws[k:k + n]
        k += n
        arrived[0] += dt * n
        yield k, fast, ref, fast.output(), ref.output()


def _clock_free(why):
    """A rejection's line without how far ahead of this machine's clock a stamp was (read from
    the clock when judged: not the same twice)."""
    return why and re.sub(r"stamp [0-9.]+ s ahead", "stamp ... s ahead", why)


def test_joint_states_read_by_their_numbers_are_judged_as_the_binding_s_messages(monkeypatch):
    """The joint-state source reads a sample of a layout it learnt from its bytes (no message
    built). On a stream of good samples and of every fault it rejects (NaN, inf, a sum past
    1e308, a jump, a stamp back or far ahead, no stamps, a nanosec past 1e9, no velocities or one to five,
    fewer positions than names, a joint missing or named twice, the names in another order), in
    takes of one to three, its verdicts, outputs and counts after each take are those of the
    same block judging the binding's own deserialisation of the same bytes; and most samples
    went by their numbers."""
    from plateflow.blocks.ros2 import fastmsg

    monkeypatch.setattr(fastmsg, "MAX_LAYOUTS", 64)  # every fault's layout learnt, so read by its numbers
    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    rng = np.random.default_rng(11)
    rotated = list(UR_JOINTS[2:] + UR_JOINTS[:2])
    t_wall, q = time.time() - 30.0, np.array(Q_HOME)
    raws = []
    for i in range(600):
        t_wall += 0.002
        q = q + rng.normal(0, 0.001, 6)
        pos, vel, names, stamp = q.copy(), rng.normal(0, 0.1, 6), rotated, t_wall
        fault = rng.choice(["none"] * 12 + ["nan", "inf", "huge", "jump", "back", "ahead", "unstamped", "nsec",
                                            "novel", "partial", "fewer", "missing", "twice", "order"])
        if fault == "nan":
            pos[rng.integers(6)] = np.nan
        elif fault == "inf":
            vel[rng.integers(6)] = -np.inf
        elif fault == "huge":
            pos[:2] = 1.5e308
        elif fault == "jump":
            pos[rng.integers(6)] += 0.5
        elif fault == "back":
            stamp = t_wall - 0.01
        elif fault == "ahead":
            stamp = t_wall + 1000.0
        elif fault == "order":
            names = list(UR_JOINTS)
            pos, vel = pos[[4, 5, 0, 1, 2, 3]], vel[[4, 5, 0, 1, 2, 3]]  # the same joints, listed from shoulder_pan
        sec, nsec = (0, 0) if fault == "unstamped" else (int(stamp), int((stamp % 1.0) * 1e9))
        if fault == "nsec":
            sec, nsec = sec - 1, nsec + 1_000_000_000
        pos, vel = pos.tolist(), vel.tolist()
        if fault == "novel":
            vel = []
        elif fault == "partial":
            vel = vel[:1 + i % 5]
        elif fault == "fewer":
            pos = pos[:5]
        elif fault == "missing":
            names, pos, vel = names[:5], pos[:5], vel[:5]
        elif fault == "twice":
            names = names[:5] + [names[0]]
        raws.append(JS(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id=""), name=names, position=pos, velocity=vel,
                       effort=[]).serialize(use_version_2=False))

    by_numbers = [0]
    for k, fast, ref, (q_f, qd_f, _), (q_r, qd_r, _) in _judged_both_ways(monkeypatch, "ros2_joint_states", 0.002,
                                                                        "sensor_msgs/msg/JointState", raws, rng, by_numbers):
        np.testing.assert_array_equal(q_f, q_r)
        np.testing.assert_array_equal(qd_f, qd_r)
        for name in ("t_fresh", "received", "rejected", "_bad"):
            assert getattr(fast, name) == getattr(ref, name), (k, name)
        assert _clock_free(fast._why) == _clock_free(ref._why), k
        assert fast._stamp == ref._stamp, k
        assert (fast._good is None) == (ref._good is None)
        if fast._good is not None:
            assert list(fast._good[0]) == list(ref._good[0]) and fast._good[1:] == ref._good[1:], k
    assert 150 < ref.received < 600 and 50 < ref.rejected
    assert by_numbers[0] > 400  # the learnt layouts' samples (the first of each went the binding's way)


def test_a_glitch_of_several_samples_is_rejected_whole_and_an_offset_that_stays_is_let_through_late(monkeypatch):
    """A driver at 500 Hz; wrist_1 reads 1 rad off for 10 samples (20 ms), then right again, then
    1 rad off for good. Plausibility is judged against the last accepted sample: all 10 glitch
    samples are rejected (judged against the one before, the second would pass) and q never
    shows the glitch; the offset that stays is let through at the first sample stamped at least
    1 rad / plausible_speed after the last accepted one (the gate holds on age meanwhile, then
    faults on the deviation)."""
    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    dt, t0 = 0.002, time.time() - 30.0
    glitch, offset = range(100, 110), 200
    stamps, raws = [], []
    for i in range(400):
        q = list(Q_HOME)
        if i in glitch or i >= offset:
            q[3] += 1.0
        stamps.append(t0 + dt * i)
        raws.append(JS(header=H(stamp=T(sec=int(stamps[i]), nanosec=int(stamps[i] % 1.0 * 1e9)), frame_id=""),
                       name=list(UR_JOINTS), position=q, velocity=[0.0] * 6, effort=[]).serialize(use_version_2=False))
    rng = np.random.default_rng(3)
    seen = []
    for k, fast, ref, (q_f, _, _), _ in _judged_both_ways(monkeypatch, "ros2_joint_states", dt,
                                                        "sensor_msgs/msg/JointState", raws, rng, [0]):
        seen.append((k, q_f[3] - Q_HOME[3], fast.received, fast.rejected))
    during = [s for s in seen if s[0] < offset]
    assert max(abs(s[1]) for s in during) < 1e-12  # the glitch never reached q
    assert during[-1][3] == len(glitch)  # every glitch sample rejected, nothing else
    # the offset: rejected until its stamp is 1 rad / plausible_speed past the last good sample's
    speed = 1.5 * math.pi
    first_ok = next(i for i in range(offset, 400) if stamps[i] - stamps[offset - 1] >= 1.0 / speed)
    k_in = next(s[0] for s in seen if abs(s[1] - 1.0) < 1e-9)
    assert first_ok < k_in <= first_ok + 3  # the take holding sample first_ok (takes of 1 to 3)
    assert seen[-1][3] == len(glitch) + (first_ok - offset)


def test_ball_samples_read_by_their_numbers_are_judged_as_the_binding_s_messages(monkeypatch):
    """The ball source reads a sample of a layout it learnt from its bytes. On a stream of good
    samples and of every fault it rejects (another frame, NaN, off the plate, a jump, a stamp
    back or far ahead, no stamps, a nanosec past 1e9), in takes of one to three, its outputs
    and counts after each take are those of the same block judging the binding's own
    deserialisation of the same bytes; and most samples went by their numbers."""
    from plateflow.blocks.ros2 import fastmsg

    monkeypatch.setattr(fastmsg, "MAX_LAYOUTS", 64)
    P, H, T = (message(n) for n in ("geometry_msgs/msg/PointStamped", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    Point = message("geometry_msgs/msg/Point")
    rng = np.random.default_rng(12)
    t_wall, xy = time.time() - 30.0, np.zeros(2)
    raws = []
    for _ in range(500):
        t_wall += 1 / 30
        xy = np.clip(xy + rng.normal(0, 0.003, 2), -0.14, 0.14)
        (x, y), frame, stamp = xy.tolist(), "plate", t_wall
        fault = rng.choice(["none"] * 10 + ["frame", "nan", "off", "jump", "back", "ahead", "unstamped", "nsec"])
        if fault == "frame":
            frame = "base_link"
        elif fault == "nan":
            y = float("nan")
        elif fault == "off":
            x = 0.3
        elif fault == "jump":
            x = -x + 0.2 * np.sign(x)
        elif fault == "back":
            stamp = t_wall - 0.5
        elif fault == "ahead":
            stamp = t_wall + 1000.0
        sec, nsec = (0, 0) if fault == "unstamped" else (int(stamp), int((stamp % 1.0) * 1e9))
        if fault == "nsec":
            sec, nsec = sec - 1, nsec + 1_000_000_000
        raws.append(P(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id=frame), point=Point(x=x, y=y, z=0.0))
                    .serialize(use_version_2=False))

    by_numbers = [0]
    for k, fast, ref, (m_f, c_f, _), (m_r, c_r, _) in _judged_both_ways(monkeypatch, "ros2_ball", 1 / 30,
                                                                      "geometry_msgs/msg/PointStamped", raws, rng, by_numbers):
        np.testing.assert_array_equal(m_f, m_r)
        assert (c_f, fast.rejected, fast.t_fresh, fast._good) == (c_r, ref.rejected, ref.t_fresh, ref._good), k
        assert _clock_free(fast._why) == _clock_free(ref._why), k
    assert 150 < ref.count < 500 and 50 < ref.rejected
    assert by_numbers[0] > 400


def _cpu_list(text: str) -> set[int]:
    """/proc's Cpus_allowed_list ("0-2,5") as a set of CPUs."""
    out = set()
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.update(range(int(lo), int(hi or lo) + 1))
    return out


@pytest.mark.parametrize("dds_first", [True, False])
def test_a_pinned_run_keeps_cyclone_s_threads_off_its_cpu(dds_first):
    """--cpu pins the run loop's thread, and the threads it starts later inherit the pin (and a
    --priority's SCHED_FIFO): Cyclone's threads, made with the participant, must exist before
    (realtime.start_dds_threads), else a spinning loop at real-time priority on that CPU starves
    them and no sample arrives; they are made on the other CPUs, where they never take the loop's
    caches. Checked on /proc's affinity of every thread, in a process of its own; the case
    without start_dds_threads shows that the check sees a pinned thread."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        pytest.skip("one CPU: nothing to pin apart")
    code = f"""
import glob, os, time
import plateflow
from plateflow.blocks.ros2 import dds
from plateflow.runners.fixedrate import realtime
graph = plateflow.load_graph({str(Path(__file__).parents[1] / "graphs" / "robot_ros2.yaml")!r})
if {dds_first}:
    realtime.start_dds_threads(graph, {cpus[-1]})
realtime.tune_process({cpus[-1]}, None)
dds.participant()
main = os.getpid()
end = time.monotonic() + 20
while time.monotonic() < end:  # a thread names itself once it runs: on a busy machine, not at once
    names = {{open(task + "/comm").read().strip() for task in glob.glob("/proc/self/task/*")}}
    if {{"recv", "tev"}} <= names:
        break
    time.sleep(0.01)
for task in glob.glob("/proc/self/task/*"):
    cpus = [line.split()[1] for line in open(task + "/status") if line.startswith("Cpus_allowed_list")][0]
    print(int(task.rsplit("/", 1)[1]) == main, open(task + "/comm").read().strip(), cpus)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines()]
    main = [r for r in rows if r[0] == "True"]
    others = [r for r in rows if r[0] == "False"]
    assert main and main[0][2] == str(cpus[-1])
    assert {"recv", "tev"} <= {r[1] for r in others}, rows  # Cyclone's receive and timed-event threads
    pinned = [r[1] for r in others if r[2] == str(cpus[-1])]
    if dds_first:
        cyclone = {r[2] for r in others if r[1] in ("recv", "tev")}
        assert not pinned and all(_cpu_list(c) == set(cpus[:-1]) for c in cyclone), rows
    else:
        assert {"recv", "tev"} <= set(pinned), rows


_DRIVER_FIRSTS = """
import sys, time
from plateflow.blocks.ros2 import dds
from plateflow.blocks.control.kinematics import UR_JOINTS
for k in range(int(sys.argv[1])):
    r = dds.reader(f"/first{k}/joint_trajectory", "trajectory_msgs/msg/JointTrajectory", dds.COMMAND_QOS)
    print("reader", k, flush=True)
    end, first = time.monotonic() + 10.0, None
    while first is None and time.monotonic() < end:
        for m in r.take(16):
            if getattr(m, "points", None):
                index = {n: i for i, n in enumerate(m.joint_names)}
                first = [m.points[0].positions[index[n]] for n in UR_JOINTS]
                break
        time.sleep(0.0005)
    print("first", k, repr(first), flush=True)
    dds.close(r)
"""


def test_the_first_command_a_just_matched_driver_takes_is_the_measured_pose_100_times_in_100():
    """A driver in another process (its own DDS participant) opens a command reader, then this
    process a gate and a command sink at 500 Hz on that topic, as a run starting against a driver
    that is up: the writer can match the reader before the reader knows the writer (discovery is
    asymmetric), and a command sent then is dropped. Whatever the driver takes first must be the
    measured pose: the gate sends its first command again for `settle`, so it is, 100 runs in 100.
    With settle 0 here, 43 of 100 first takes were a later command (dropped before the reader
    matched, or replaced in its one-deep history before the driver took it)."""
    import ast
    import subprocess
    import sys

    settle, runs = 0.1, 100

    child = subprocess.Popen([sys.executable, "-c", _DRIVER_FIRSTS, str(runs)], stdout=subprocess.PIPE, text=True)
    rng = np.random.default_rng(5)
    firsts, measured = [], []
    try:
        for k in range(runs):
            assert child.stdout.readline().split() == ["reader", str(k)]
            q = np.array(Q_HOME) + rng.normal(0, 1e-3, 6)  # the measured pose
            target = q + 0.02  # a target the ramp moves toward at once
            sink = make("ros2_joint_command", dt=0.002, topic=f"/first{k}/joint_trajectory")
            gate = make("safety_gate", dt=0.002, settle=settle)
            sink.activate()
            t_next, sent_until = time.monotonic(), None
            while sent_until is None or time.monotonic() < sent_until:
                link = sink.output()
                cmd, send, *_ = gate.output(target, q, 0.0, 0.0, 7.0, 1.0, 1.0, link)
                sink.update(cmd, send)
                if send and sent_until is None:
                    sent_until = time.monotonic() + 0.2
                t_next += 0.002
                time.sleep(max(0.0, t_next - time.monotonic()))
            line = child.stdout.readline().split(maxsplit=2)
            assert line[:2] == ["first", str(k)]
            firsts.append(ast.literal_eval(line[2]))
            measured.append(q)
            sink.deactivate()
    finally:
        child.kill()
        child.wait()
    got = [f is not None and np.array_equal(np.array(f), m) for f, m in zip(firsts, measured)]
    assert sum(got) == runs, f"{runs - sum(got)} of {runs} lost: {[i for i, ok in enumerate(got) if not ok]}"


def test_each_test_process_has_a_dds_domain_of_its_own():
    """A process started from a test process, with its environment (as pytest -n starts its
    workers), that loads the tests' conftest takes a DDS domain of its own, not the inherited
    one: two emulators in one domain steer each other's runners."""
    import subprocess
    import sys

    from conftest import ROOT

    if os.environ.get("PLATEFLOW_TEST_DOMAIN") != os.environ["ROS_DOMAIN_ID"]:
        pytest.skip("ROS_DOMAIN_ID set by the caller")
    code = "import os, sys; sys.path.insert(0, sys.argv[1]); import conftest; print(os.environ['ROS_DOMAIN_ID'])"
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "tests")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert 100 <= int(out.stdout) < 200 and out.stdout.strip() != os.environ["ROS_DOMAIN_ID"]


def test_a_joint_state_stamped_as_the_one_before_is_rejected(monkeypatch):
    """A driver resending its sample (the same header stamp, the joints moved a hair): rejected,
    q holds the first; a stamp 1 ns later is taken."""
    JS, H, T = message("sensor_msgs/msg/JointState"), message("std_msgs/msg/Header"), message("builtin_interfaces/msg/Time")
    sec = int(time.time()) - 30

    def sample(nsec, dq):
        q = list(Q_HOME)
        q[0] += dq
        return JS(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id=""), name=list(UR_JOINTS), position=q,
                  velocity=[0.0] * 6, effort=[]).serialize(use_version_2=False)

    raws = [sample(1000, 0.0), sample(1000, 1e-4), sample(2000001, 2e-4)]
    rng = type("One", (), {"integers": staticmethod(lambda lo, hi: 1)})()  # takes of one sample
    seen = [(q[0] - Q_HOME[0], fast.rejected, fast._why) for _, fast, _, (q, _, _), _ in
            _judged_both_ways(monkeypatch, "ros2_joint_states", 0.002, "sensor_msgs/msg/JointState", raws, rng, [0])]
    assert seen[0][:2] == (0.0, 0.0)
    assert seen[1][:2] == (0.0, 1.0) and "from the previous sample's (not increasing)" in seen[1][2]
    assert seen[2][0] == pytest.approx(2e-4, abs=1e-12) and seen[2][1] == 1.0


@pytest.mark.parametrize("x, taken", [(0.17 - 1e-6, True), (0.17 + 1e-6, False)])
def test_a_ball_sample_is_taken_up_to_the_plate_s_edge_plus_its_margin_and_not_past(monkeypatch, x, taken):
    """plate_size 0.30 m, plate_margin 0.02 m: |x| <= 0.17 m is taken, a micrometre past is not."""
    P, H, T = (message(n) for n in ("geometry_msgs/msg/PointStamped", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    Point = message("geometry_msgs/msg/Point")
    sec = int(time.time()) - 30
    raws = [P(header=H(stamp=T(sec=sec, nanosec=0), frame_id="plate"), point=Point(x=0.169, y=0.0, z=0.0)),
            P(header=H(stamp=T(sec=sec, nanosec=100_000_000), frame_id="plate"), point=Point(x=x, y=0.0, z=0.0))]
    raws = [m.serialize(use_version_2=False) for m in raws]
    rng = type("One", (), {"integers": staticmethod(lambda lo, hi: 1)})()
    *_, last = _judged_both_ways(monkeypatch, "ros2_ball", 1 / 30, "geometry_msgs/msg/PointStamped", raws, rng, [0])
    _, fast, _, out, _ = last
    assert fast.rejected == (0.0 if taken else 1.0)
    assert (out[0][0] == x) == taken
