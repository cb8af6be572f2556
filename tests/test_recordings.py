"""MCAP logs, recording replay, `plateflow plot` and the live Foxglove view.

The MCAP log is read back by two readers that share no code with the writer's side of
plateflow: rosbags' rosbag2 reader (CDR deserialised by rosbags) and the mcap package's reader
with mcap_ros2's decoder (CDR decoded from the file's own ros2msg schemas). Both must give the
values of the CSV log written by the same run, and the schemas must be the ROS 2 definitions.
"""

import json
import os
import re
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT

from plateflow.runners.cli import main
from plateflow.runners.recordings.readback import read_log

SIM = str(ROOT / "graphs" / "sim_closed_loop.yaml")
CONTROLLER = str(ROOT / "graphs" / "ball_on_plate_pose.yaml")  # the controller of the shipped closed loops
SIGNALS = "X_true,r,q,q_target,on_plate,plate=motion.R_WP,ctl.pid_x.u,qdot=firmware.qdot"
UR = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
# the ROS 2 Humble definitions as the ROS 2 sources write them (sensor_msgs/msg/JointState.msg,
# geometry_msgs/msg/PointStamped.msg), without their comments, types named in full
JOINT_STATE_MSG = ["std_msgs/Header header", "string[] name", "float64[] position", "float64[] velocity", "float64[] effort"]
POINT_STAMPED_MSG = ["std_msgs/Header header", "geometry_msgs/Point point"]  # the type named in full, as rosbag2 writes it


@pytest.fixture(scope="module")
def sim_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    rc = main(["run", SIM, "--duration", "2", "--set", "camera.seed=3", "--signals", SIGNALS, "--log-rate", "100",
               "--log", str(d / "run.csv"), "--log", str(d / "run.mcap")])
    assert rc == 0
    return d / "run.csv", d / "run.mcap"


def csv_table(path):
    log = read_log(path)
    return log.t, log.signals


def rosbags_read(path):
    """{topic: [(stamp ns, message)]} and {topic: (msgtype, msgdef)} via rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out, types = {}, {}
    with Reader(path) as r:
        for c in r.connections:
            types[c.topic] = (c.msgtype, c.msgdef.data)
            if c.msgtype not in ts.types:  # foxglove_msgs: the file's own ros2msg text, as rosbags' users register it
                ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        for conn, stamp, raw in r.messages():
            out.setdefault(conn.topic, []).append((stamp, ts.deserialize_cdr(raw, conn.msgtype)))
    return out, types


def mcap_read(path):
    """{topic: [(log time ns, decoded message)]}, the schemas and the metadata via mcap + mcap_ros2."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, schemas = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
        f.seek(0)
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    return out, schemas, meta


def column_topics(mcap_path) -> dict[str, str]:
    """{column: its first topic}, from the file's plateflow.columns metadata."""
    meta = mcap_read(mcap_path)[2]["plateflow.columns"]
    return {json.loads(v)["column"]: topic for topic, v in meta.items()}


def message_values(rows, msgs, topic, want_shape):
    m = rows[0][1]
    if hasattr(m, "position"):
        got = [r.position if len(r.position) else r.velocity for _, r in rows]
    elif hasattr(m, "point"):
        got = [[r.point.x, r.point.y] for _, r in rows]
        if want_shape[1:] == (4,):
            got = np.hstack([got, [[r.vector.x, r.vector.y] for _, r in msgs[topic + "/velocity"]]])
    else:
        got = np.array([r.data for _, r in rows])
    return np.asarray(got, float).reshape((len(rows),) + want_shape[1:])


def assert_mcap_equals_csv(mcap_path, csv_path, wall_clock=False):
    """Through both independent readers, every column's messages are stamped on rows of the CSV
    with the CSV's values there, and between two of its messages the CSV holds the column's
    value (a signal is logged on the ticks its block ran; the CSV has a row on every tick any
    logged block ran). Stamps: the CSV's t (simulated), or on the wall clock the first tick's
    wall time plus the CSV's t (the tick grid), to the nanosecond's rounding."""
    t, cols = csv_table(csv_path)
    topics = column_topics(mcap_path)
    t_ns = np.round(t * 1e9).astype(np.int64)
    for read in (rosbags_read, mcap_read):
        msgs = read(mcap_path)[0]
        t0 = min(s for rows in msgs.values() for s, _ in rows) if wall_clock else 0
        if wall_clock:
            assert abs(t0 / 1e9 - time.time()) < 3600  # wall time, of this session
        for name, want in cols.items():
            rows = msgs[topics[name]]
            ns = np.array([s for s, _ in rows], dtype=np.int64) - t0
            at = np.searchsorted(t_ns, ns)
            assert at[0] == 0 and np.all(np.abs(t_ns[np.minimum(at, t.size - 1)] - ns) <= 1), name  # on the CSV's rows
            got = message_values(rows, msgs, topics[name], want.shape)
            np.testing.assert_array_equal(got, want[at], err_msg=name)
            held = np.searchsorted(at, np.arange(t.size), side="right") - 1
            np.testing.assert_array_equal(want, got[held], err_msg=f"{name}: the CSV holds it between messages")


def test_mcap_values_equal_the_csv_through_both_readers(sim_logs):
    csv_path, mcap_path = sim_logs
    t, cols = csv_table(csv_path)
    assert t.size == 200
    for read in (rosbags_read, mcap_read):
        msgs = read(mcap_path)[0]
        assert set(msgs) == {"/X_true", "/X_true/velocity", "/r", "/r/velocity", "/joint_states", "/q_target", "/on_plate",
                             "/plate", "/ctl/pid_x/u", "/qdot", "/tf", "/plate/tilt", "/scene"}
        for topic, rows in msgs.items():
            on = t if topic not in ("/tf", "/plate/tilt", "/scene") else t[::3]  # the scene: every third row
            stamps = np.array([s for s, _ in rows]) / 1e9
            np.testing.assert_allclose(stamps, on, atol=1e-9, rtol=0, err_msg=topic)
            headers = [m.header.stamp.sec + m.header.stamp.nanosec / 1e9 for _, m in rows if hasattr(m, "header")]
            if headers:
                np.testing.assert_allclose(headers, on, atol=1e-9, rtol=0)
        q = [m for _, m in msgs["/joint_states"]]
        assert all(list(m.name) == UR for m in q)
        np.testing.assert_array_equal([m.position for m in q], cols["q"])
        np.testing.assert_array_equal([m.velocity for _, m in msgs["/qdot"]], cols["qdot"])
        assert all(len(m.velocity) == 0 for m in q) and all(len(m.position) == 0 for _, m in msgs["/qdot"])
        ball = np.array([[m.point.x, m.point.y, m.point.z] for _, m in msgs["/X_true"]])
        speed = np.array([[m.vector.x, m.vector.y, m.vector.z] for _, m in msgs["/X_true/velocity"]])
        np.testing.assert_array_equal(ball[:, :2], cols["X_true"][:, :2])
        np.testing.assert_array_equal(speed[:, :2], cols["X_true"][:, 2:])
        assert not ball[:, 2].any() and all(m.header.frame_id == "plate" for _, m in msgs["/X_true"])
        np.testing.assert_array_equal([[m.point.x, m.point.y] for _, m in msgs["/r"]], cols["r"][:, :2])
        np.testing.assert_array_equal([m.data for _, m in msgs["/ctl/pid_x/u"]], cols["ctl.pid_x.u"])
        np.testing.assert_array_equal([m.data for _, m in msgs["/on_plate"]], cols["on_plate"])
        # the quaternion, turned back into a matrix by hand (Hamilton, x y z w), is the logged R_WP
        for (_, m), R in zip(msgs["/plate"], cols["plate"].reshape(-1, 3, 3)):
            x, y, z, w = m.quaternion.x, m.quaternion.y, m.quaternion.z, m.quaternion.w
            Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                           [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                           [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            np.testing.assert_allclose(Rq, R, atol=1e-12)
            assert m.header.frame_id == "world"
    assert abs(cols["plate"][:, 2]).max() > 0.05  # the plate did tilt: the quaternion check has something to check


def test_the_mcap_scene_is_the_plant_s_plate_and_ball(sim_logs):
    """/tf's world -> plate rotation is the plant's R_WP (plate_motion's own, logged as `plate`),
    plate -> ball is the true ball position, /plate/tilt is acos(R_WP[2, 2]), and /scene's
    markers put the plate and the ball where /tf does; at the scene's 1/3 of the log's rows
    (100 Hz log, the scene at 33 Hz: every third row)."""
    from scipy.spatial.transform import Rotation

    csv_path, mcap_path = sim_logs
    t, cols = csv_table(csv_path)
    msgs = rosbags_read(mcap_path)[0]
    rows = np.arange(0, t.size, 3)
    tf = [m for _, m in msgs["/tf"]]
    assert [(x.header.frame_id, x.child_frame_id) for x in tf[0].transforms] == [("world", "plate"), ("plate", "ball")]
    plate = np.array([[getattr(x.transforms[0].transform.rotation, c) for c in "xyzw"] for x in tf])
    np.testing.assert_allclose(Rotation.from_quat(plate).as_matrix(), cols["plate"][rows].reshape(-1, 3, 3), atol=1e-9)
    ball = np.array([[x.transforms[1].transform.translation.x, x.transforms[1].transform.translation.y] for x in tf])
    np.testing.assert_array_equal(ball, cols["X_true"][rows, :2])
    # the ball's centre above the plate frame (the plate's mid-plane): its radius 20 mm and half the
    # plate's 5 mm thickness, by hand
    np.testing.assert_allclose([x.transforms[1].transform.translation.z for x in tf], 0.0225, rtol=0, atol=1e-15)
    tilt = np.array([m.data for _, m in msgs["/plate/tilt"]])
    np.testing.assert_allclose(tilt, np.arccos(cols["plate"][rows, 8]), atol=1e-9)
    for (_, scene), x in zip(msgs["/scene"], tf):
        arm, plate, ball, target = scene.entities
        assert [e.id for e in scene.entities] == ["arm", "plate", "ball", "target"]
        assert {e.frame_id for e in scene.entities} == {"world"} and len(arm.lines[0].points) == 7
        cube, sphere = plate.cubes[0], ball.spheres[0]
        assert len(target.spheres) == 1 and not (plate.spheres or ball.cubes)
        p = x.transforms[0].transform.translation
        assert (cube.pose.position.x, cube.pose.position.y, cube.pose.position.z) == (p.x, p.y, p.z)
        R = Rotation.from_quat([getattr(cube.pose.orientation, c) for c in "xyzw"]).as_matrix()
        b = x.transforms[1].transform.translation
        np.testing.assert_allclose([sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z],
                                   np.array([p.x, p.y, p.z]) + R @ [b.x, b.y, 0.0225], atol=1e-12)


def test_mcap_schemas_are_the_ros2_definitions_and_the_run_is_described(sim_logs):
    _, mcap_path = sim_logs
    decoded, schemas, meta = mcap_read(mcap_path)
    scene = decoded["/scene"][0][1]  # mcap_ros2's decoder, from the file's own schema text
    assert [e.id for e in scene.entities] == ["arm", "plate", "ball", "target"] and len(scene.entities[0].lines[0].points) == 7
    assert schemas["/joint_states"] == ("sensor_msgs/msg/JointState", "ros2msg", "cdr")
    assert schemas["/X_true"][0] == "geometry_msgs/msg/PointStamped"
    assert schemas["/X_true/velocity"][0] == "geometry_msgs/msg/Vector3Stamped"
    assert schemas["/plate"][0] == "geometry_msgs/msg/QuaternionStamped"
    assert schemas["/ctl/pid_x/u"][0] == "std_msgs/msg/Float64"
    assert schemas["/tf"][0] == "tf2_msgs/msg/TFMessage" and schemas["/scene"][0] == "foxglove_msgs/msg/SceneUpdate"
    types = rosbags_read(mcap_path)[1]
    for topic, expected in (("/joint_states", JOINT_STATE_MSG), ("/X_true", POINT_STAMPED_MSG)):
        text = types[topic][1]
        own = text.split("=" * 80)[0].strip().splitlines()
        assert own == expected
        assert "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec" in text  # ROS 2's Time, not ROS 1's `time`
    run = {k: json.loads(v) for k, v in meta["plateflow"].items()}
    assert run["graph"] == SIM and run["overrides"] == ["camera.seed=3"] and run["rate_hz"] == 1500
    assert run["clock"] == "simulated" and run["signals"]["plate"] == "motion.R_WP"


def test_read_log_gives_the_same_table_from_either_file(sim_logs):
    a, b = read_log(sim_logs[0]), read_log(sim_logs[1])
    np.testing.assert_allclose(a.t, b.t, atol=1e-9, rtol=0)
    assert list(a.signals) == list(b.signals)
    for name in a.signals:
        np.testing.assert_allclose(a.signals[name].reshape(a.t.size, -1), b.signals[name].reshape(b.t.size, -1),
                                   atol=1e-12, rtol=0, err_msg=name)


def test_plot_redraws_a_log(sim_logs, tmp_path, capsys):
    for log in sim_logs:
        out = tmp_path / f"{log.suffix[1:]}.png"
        assert main(["plot", str(log), "-o", str(out)]) == 0
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "(X_true, r, q, qdot; 200 samples" in capsys.readouterr().out  # run --plot's figure
    assert main(["plot", str(sim_logs[1]), "--signals", "q,q_target", "-o", str(tmp_path / "q.png")]) == 0
    assert "(q, q_target; 200 samples" in capsys.readouterr().out  # named signals: per-signal panels
    assert main(["plot", str(sim_logs[1]), "--signals", "q,nope", "-o", str(tmp_path / "x.png")]) == 2
    assert "no signal 'nope' in the log" in capsys.readouterr().err
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file")
    assert main(["plot", str(tmp_path / "bad.mcap"), "-o", str(tmp_path / "x.png")]) == 2
    assert "not a readable MCAP file" in capsys.readouterr().err


def test_a_recorded_run_replays_through_the_controller_with_identical_targets(tmp_path):
    rec = tmp_path / "sim.mcap"
    assert main(["run", SIM, "--duration", "3", "--log-rate", "30", "--log", str(rec),
                 "--signals", "q=firmware.q,X=estimator.X,r=reference.r,q_target=ctl.q_target"]) == 0
    out = tmp_path / "replay.csv"
    assert main(["run", CONTROLLER, "--inputs", str(rec), "--map", "/joint_states=q,/X=X,/r=r", "--log", str(out)]) == 0
    live, replay = read_log(rec), read_log(out)
    assert replay.t.size == live.t.size == 90
    np.testing.assert_array_equal(replay.signals["q_target"], live.signals["q_target"])
    assert np.ptp(live.signals["q_target"][:, 3]) > 0.02  # the wrist moved: the targets are worth comparing


def write_bag(path, storage, joint_names, stamps, ball_delay=0, recorded=None):
    """A rosbag2 recording written by rosbags: joint states (in `joint_names` order) on /joint_states
    at `stamps` (ns) and, every other one, ball points on /ball stamped `ball_delay` ns later; each
    recorded 5 ms after its stamp, or at `recorded` (ns, the joint states')."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        ball = w.add_connection("/ball", "geometry_msgs/msg/PointStamped", typestore=ts)
        def header(ns):
            return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                            frame_id="plate")

        for i, ns in enumerate(stamps):
            q = {n: 0.01 * i + k for k, n in enumerate(UR)}
            msg = T["sensor_msgs/msg/JointState"](header=header(ns), name=joint_names, position=np.array([q[n] for n in joint_names]),
                                                  velocity=np.zeros(0), effort=np.zeros(0))
            w.write(js, ns + 5_000_000 if recorded is None else recorded[i], ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
            if i % 2 == 0:  # the ball at half the rate, recorded 5 ms after its stamp
                point = T["geometry_msgs/msg/Point"](x=0.001 * i, y=-0.002 * i, z=0.0)
                p = T["geometry_msgs/msg/PointStamped"](header=header(ns + ball_delay), point=point)
                w.write(ball, ns + ball_delay + 5_000_000, ts.serialize_cdr(p, "geometry_msgs/msg/PointStamped"))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_rosbag2_folder_replays_on_its_stamps_joints_matched_by_name(tmp_path, storage):
    from plateflow.runners.recordings.bagreplay import NEVER, read_recording

    shuffled = [UR[i] for i in (3, 0, 5, 1, 4, 2)]
    t0 = 1_700_000_000 * 10**9
    dt = 1 / 30
    stamps = [t0 + round(i * dt * 1e9) + (2_000_000 if i % 3 == 0 else -1_000_000) for i in range(12)]  # jitter < dt/2
    write_bag(tmp_path / "rec", storage, shuffled, stamps)
    shapes = {"q": (6,), "meas": (2,), "seq": (), "age": (), "qa": ()}
    defaults = {n: np.zeros(s) for n, s in shapes.items()}
    rep = read_recording(tmp_path / "rec", "/joint_states=q,/ball.point.x=seq,/ball=meas,/ball:age=age,/joint_states:seq=qa",
                         {"q": (6,), "meas": (2,), "seq": (), "age": (), "qa": ()}, defaults, dt)
    assert rep.t.size == 12 and rep.missing == []
    # joints by name, in UR order: q[k] = 0.01 i + k at tick i
    np.testing.assert_allclose(rep.values["q"], [[0.01 * i + k for k in range(6)] for i in range(12)], atol=1e-15)
    np.testing.assert_array_equal(rep.values["qa"], np.arange(1, 13))
    # the ball, sampled at even i (stamped as the joints: the header stamp is the time), held between
    np.testing.assert_allclose(rep.values["meas"], [[0.001 * (i - i % 2), -0.002 * (i - i % 2)] for i in range(12)])
    np.testing.assert_allclose(rep.values["seq"], [0.001 * (i - i % 2) for i in range(12)])
    # age at tick i: tick time minus the stamp of the ball sample held
    held = [stamps[i - i % 2] for i in range(12)]
    np.testing.assert_allclose(rep.values["age"], [max(0.0, i * dt - (s - stamps[0]) / 1e9) for i, s in enumerate(held)],
                               atol=1e-12)
    assert rep.values["age"][1] > 0.03  # one tick after a ball sample, one tick old (plus the jitter)
    assert NEVER > 1e6


def test_nearest_takes_the_sample_nearest_each_tick_not_the_last_within_half_a_tick(tmp_path):
    """Joint states at 500 Hz from t0 (0, 2, ..., 32 ms), replayed at 30 Hz: tick 0 is nearest the
    sample at 0 ms, tick 1 (33.3 ms) the one at 34 ms (0.67 ms ahead, under half a tick) over the
    one at 32 ms (1.33 ms behind). The old rule gave tick 0 the sample
    at 16 ms, the last that rounds to it."""
    from plateflow.runners.recordings.bagreplay import read_recording

    t0, dt = 1_700_000_000 * 10**9, 1 / 30
    stamps = [t0 + i * 2_000_000 for i in range(18)]  # 0 ... 34 ms
    write_bag(tmp_path / "rec", "mcap", UR, stamps)
    rep = read_recording(tmp_path / "rec", "/joint_states=q", {"q": (6,)}, {"q": np.zeros(6)}, dt, rule="nearest")
    assert rep.t.size == 2
    assert rep.values["q"][0][0] == 0.0 and rep.values["q"][1][0] == pytest.approx(0.17)  # samples 0 and 17


@pytest.mark.parametrize("ahead, takes", [(0.4, True), (0.49, True), (0.51, False), (0.6, False)])
def test_nearest_takes_a_later_sample_only_under_half_a_tick_ahead(tmp_path, ahead, takes):
    """Samples at 0 and at (1 + ahead) ticks, replayed at 30 Hz with `nearest`: tick 1 is one tick
    after the first and `ahead` ticks before the second, nearer the second in every case; it
    takes the second only when that is less than half a tick ahead, else holds the first. Tick 2
    takes the second (behind it by 1 - ahead), tick 3 the third, stamped on it."""
    from plateflow.runners.recordings.bagreplay import read_recording

    t0, dt = 1_700_000_000 * 10**9, 1 / 30
    write_bag(tmp_path / "rec", "mcap", UR, [t0, t0 + round((1 + ahead) * dt * 1e9), t0 + round(3 * dt * 1e9)])
    rep = read_recording(tmp_path / "rec", "/joint_states=q", {"q": (6,)}, {"q": np.zeros(6)}, dt, rule="nearest")
    assert [round(v[0] / 0.01) for v in rep.values["q"]] == [0, 1 if takes else 0, 1, 2]


def test_causal_replay_never_feeds_a_tick_a_later_sample_and_nearest_does(tmp_path):
    """Joint states stamped 10 ms after their 30 Hz tick (less than half a tick): causal, each
    arrives at the next tick (and tick 0, the first sample's, keeps it); nearest, at its own."""
    from plateflow.runners.recordings.bagreplay import read_recording

    t0, dt = 1_700_000_000 * 10**9, 1 / 30
    stamps = [t0] + [t0 + round(i * dt * 1e9) + 10_000_000 for i in range(1, 8)]
    write_bag(tmp_path / "rec", "mcap", UR, stamps)
    args = ("/joint_states=q", {"q": (6,)}, {"q": np.zeros(6)}, dt)
    causal = read_recording(tmp_path / "rec", *args)
    nearest = read_recording(tmp_path / "rec", *args, rule="nearest")
    sample = np.array([[0.01 * i + k for k in range(6)] for i in range(8)])
    np.testing.assert_allclose(nearest.values["q"], sample, atol=1e-15)
    assert causal.t.size == 9  # the last sample lands on tick 8
    np.testing.assert_allclose(causal.values["q"], np.vstack([sample[:1], sample]), atol=1e-15)
    for k in range(causal.t.size):  # whatever tick k holds was stamped at or before it
        i = int(round(causal.values["q"][k][0] / 0.01))
        assert stamps[i] <= t0 + k * dt * 1e9 + 1_000


def test_replayed_stamps_on_two_clocks_are_one_line_in_bounded_memory(tmp_path, capsys):
    """Joint states on wall time, the ball on sim time (stamps from 0): a span of 1.7e9 s."""
    from plateflow.runners.cli import main

    write_bag(tmp_path / "mixed", "mcap", UR, [1_700_000_000 * 10**9 + i * 10**7 for i in range(4)],
              ball_delay=-1_700_000_000 * 10**9 + 10**9)
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert main(["run", CONTROLLER, "--inputs", str(tmp_path / "mixed"), "--map", "/joint_states=q,/ball=X"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "stamps span 1.7e+09 s" in err and "two clocks in one recording" in err
    assert "/ball from 1.000000 s" in err and "/joint_states to 1700000000.030000 s" in err
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # kB: no 2 TiB array


def test_before_a_topic_sends_its_input_keeps_the_default(tmp_path):
    from plateflow.runners.recordings.bagreplay import NEVER, read_recording

    t0, dt = 10**18, 0.1
    write_bag(tmp_path / "rec", "mcap", UR, [t0 + round(i * dt * 1e9) for i in range(5)], ball_delay=5_000_000)
    # ticks of 1 ms from the first joint state; the ball's first sample is stamped 5 ms later
    rep = read_recording(tmp_path / "rec", "/joint_states=q,/ball:age=age,/ball:seq=seq", {"q": (6,), "age": (), "seq": ()},
                         {"q": np.full(6, 7.0), "age": np.zeros(()), "seq": np.zeros(())}, 0.001)
    first_ball = round(5e-3 / 0.001)
    assert (rep.values["seq"][:first_ball] == 0).all() and rep.values["seq"][first_ball] == 1
    assert (rep.values["age"][:first_ball] == NEVER).all() and rep.values["age"][first_ball] == 0.0
    assert rep.values["q"][0].tolist() == [0.0, 1, 2, 3, 4, 5]


def test_bad_recordings_get_clear_errors(tmp_path, capsys):
    from mcap.writer import Writer

    write_bag(tmp_path / "ok", "mcap", UR, [10**18 + i * 10**7 for i in range(4)])
    write_bag(tmp_path / "back", "mcap", UR, [10**18 + i * 10**7 for i in (0, 1, 3, 2)],
              recorded=[10**18 + i * 10**7 for i in range(4)])  # recorded in order, the stamps going back
    with open(tmp_path / "odd.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("my_msgs/msg/Thing", "ros2msg", b"float64 x\nfloat64 y\nThing2 z")
        cid = w.register_channel("/thing", "cdr", sid)
        w.add_message(cid, log_time=1, data=b"\x00\x01\x00\x00" + b"\x00" * 16, publish_time=1)
        w.finish()
    (tmp_path / "empty.mcap").write_bytes(b"")
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as BagWriter
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with BagWriter(tmp_path / "words_bag", version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/words", "std_msgs/msg/String", typestore=ts)
        for i in range(3):
            w.write(c, 10**18 + i * 10**7, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data=f"hello {i}"),
                                                             "std_msgs/msg/String"))
    (tmp_path / "words.mcap").symlink_to(next((tmp_path / "words_bag").glob("*.mcap")))
    cases = [
        (["--inputs", str(tmp_path / "ok"), "--map", "/nothere=q"], "no topic /nothere in the recording (topics: /ball, /joint_states)"),
        (["--inputs", str(tmp_path / "ok"), "--map", "/joint_states=nope"], "nope is not an input of the graph"),
        (["--inputs", str(tmp_path / "ok"), "--map", "joint_states=q"], "expected TOPIC=INPUT"),
        (["--inputs", str(tmp_path / "ok"), "--map", "/joint_states=q,/ball=q"], "input q is mapped twice"),
        (["--inputs", str(tmp_path / "ok"), "--map", "/ball=q"], "3 values for an input of shape [6]"),
        (["--inputs", str(tmp_path / "ok"), "--map", "/joint_states:age=q"], "a age is a scalar"),
        (["--inputs", str(tmp_path / "back"), "--map", "/joint_states=q"], "/joint_states sample 4: its stamp goes back 0.010000 s"),
        (["--inputs", str(tmp_path / "odd.mcap"), "--map", "/thing=q"], "/thing has the unknown type my_msgs/msg/Thing"),
        (["--inputs", str(tmp_path / "empty.mcap"), "--map", "/x=q"], "not a readable ROS 2 recording"),
        (["--inputs", str(ROOT / "graphs" / "examples" / "step_replay.csv"), "--map", "/x=q"], "is a CSV file"),
        (["--inputs", str(tmp_path / "does_not_exist") + "/"], "does_not_exist/: no such file or folder"),
        (["--inputs", str(tmp_path / "words.mcap"), "--map", "/words=q"],
         "words.mcap: /words sample 1: std_msgs/msg/String's data is not numbers ('hello 0')"),
        (["--map", "/x=q"], "--map goes with --inputs"),
    ]
    for args, message in cases:
        assert main(["run", CONTROLLER, *args]) == 2, args
        err = capsys.readouterr().err
        assert message in err, (args, err)
        assert "Traceback" not in err


def test_live_view_serves_the_signals_and_the_scene():
    from websockets.sync.client import connect

    p = subprocess.Popen([sys.executable, "-m", "plateflow", "run", SIM, "--live", "--live-port", "0", "--duration", "20"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = ""
        while "live: ws://" not in line:
            line = p.stdout.readline()
            assert line or p.poll() is None, "the run ended before serving"
        url = re.search(r"ws://[\d.]+:\d+", line).group(0)
        with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=30) as ws:
            channels = {}
            while not channels:
                m = json.loads(ws.recv(timeout=30))
                if m["op"] == "advertise":
                    channels = {c["topic"]: c for c in m["channels"]}
            # the topics and the types of an MCAP log of the same run
            assert {"/X_true", "/X_true/velocity", "/X_est", "/r", "/joint_states", "/q_target", "/on_plate", "/tf",
                    "/plate/tilt", "/scene"} <= set(channels)
            assert channels["/scene"]["schemaName"] == "foxglove_msgs/msg/SceneUpdate"
            assert channels["/joint_states"]["schemaName"] == "sensor_msgs/msg/JointState"
            assert all(c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg" for c in channels.values())
            want = {1: "/X_true", 2: "/scene"}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": channels[t]["id"]}
                                                                      for i, t in want.items()]}))
            got = {t: [] for t in want.values()}
            log_ns = {t: [] for t in want.values()}
            end = time.monotonic() + 60
            while min(map(len, got.values())) < 5 and time.monotonic() < end:
                m = ws.recv(timeout=30)
                if isinstance(m, bytes) and m[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sub, ns = struct.unpack_from("<IQ", m, 1)
                    got[want[sub]].append(m[13:])
                    log_ns[want[sub]].append(ns)
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        ts = get_typestore(Stores.ROS2_HUMBLE)
        ts.register(get_types_from_msg(channels["/scene"]["schema"], "foxglove_msgs/msg/SceneUpdate"))  # as advertised
        ball = [ts.deserialize_cdr(b, "geometry_msgs/msg/PointStamped") for b in got["/X_true"]]
        assert len(ball) >= 5 and all(b.header.frame_id == "plate" for b in ball)
        stamps = [b.header.stamp.sec + b.header.stamp.nanosec / 1e9 for b in ball]
        assert stamps == sorted(stamps) and 0.02 < np.median(np.diff(stamps)) < 0.05  # 30 Hz
        # each stamped as the log stamps it: the ball with the 500 Hz plant tick that computed it (a
        # multiple of 2 ms, up to 2 ms before the view's 30 Hz tick), the scene with that tick
        ns = np.array([b.header.stamp.sec * 10**9 + b.header.stamp.nanosec for b in ball])
        assert np.all(ns % 2_000_000 == 0) and np.array_equal(ns, log_ns["/X_true"]), ns
        frames = np.array(log_ns["/scene"]) * 30 / 1e9
        assert np.allclose(frames, np.round(frames), atol=1e-6), frames
        scenes = [ts.deserialize_cdr(b, "foxglove_msgs/msg/SceneUpdate") for b in got["/scene"]]
        assert all([(e.id, len(e.lines), len(e.cubes), len(e.spheres)) for e in s.entities]
                   == [("arm", 1, 0, 0), ("plate", 0, 1, 0), ("ball", 0, 0, 1), ("target", 0, 0, 1)] for s in scenes)
    finally:
        p.terminate()
        p.wait(timeout=30)


def test_a_quaternion_topic_replays_into_a_rotation_input_in_the_right_component_order(tmp_path):
    """geometry_msgs/QuaternionStamped (x, y, z, w) into a 3 x 3 input: the matrix of a turn of
    0.4 rad about (1, 2, 3)/|.|, by Rodrigues' formula (a component order swapped, x y z w read
    as w x y z, gives another matrix)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from plateflow.runners.recordings.bagreplay import read_recording

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    n = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    angle = 0.4
    x, y, z = np.sin(angle / 2) * n
    w = np.cos(angle / 2)
    t0 = 10**18
    with Writer(tmp_path / "rot", version=8, storage_plugin=StoragePlugin.MCAP) as wr:
        c = wr.add_connection("/plate", "geometry_msgs/msg/QuaternionStamped", typestore=ts)
        for i in range(3):
            ns = t0 + i * 10**7
            msg = T["geometry_msgs/msg/QuaternionStamped"](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                                frame_id="world"),
                quaternion=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))
            wr.write(c, ns, ts.serialize_cdr(msg, "geometry_msgs/msg/QuaternionStamped"))
    rep = read_recording(tmp_path / "rot", "/plate=R", {"R": (3, 3)}, {"R": np.eye(3)}, 0.01)
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    np.testing.assert_allclose(rep.values["R"], [R] * 3, atol=1e-12)


def test_a_matrix_signal_is_logged_as_a_float64_multiarray_with_its_dims_and_strides(tmp_path):
    """J_r (3 x 6) of a run: the layout read back by the independent decoder (mcap-ros2-support)
    has dims [3, 6], strides [18, 6] (row-major, ROS's convention), and data equal to the CSV's."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "j.mcap"
    csv = tmp_path / "j.csv"
    assert main(["run", SIM, "--duration", "0.2", "--log", str(out), "--log", str(csv),
                 "--signals", "J=ctl.kin.J_r"]) == 0
    with open(out, "rb") as f:
        msgs = [m for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/J"])]
    assert msgs
    dims = msgs[0].layout.dim
    assert [(d.size, d.stride) for d in dims] == [(3, 18), (6, 6)] and msgs[0].layout.data_offset == 0
    t, cols = csv_table(csv)
    np.testing.assert_array_equal(np.array([m.data for m in msgs]).reshape(-1, 3, 6), cols["J"].reshape(-1, 3, 6))


def _killed_run(tmp_path, writers_too: bool):
    """A real-time run logging k.mcap and k.csv, SIGKILLed once the MCAP holds a few chunks;
    with writers_too its log writers are SIGKILLed first (a power cut), else they live on."""
    import signal as sig

    from plateflow.runners.recordings.writer import CHUNK_BYTES

    k, c = tmp_path / "k.mcap", tmp_path / "k.csv"
    p = subprocess.Popen([sys.executable, "-m", "plateflow", "run", SIM, "--realtime", "--duration", "120",
                          "--log", str(k), "--log", str(c)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 120
        while (not k.exists() or k.stat().st_size < 2 * CHUNK_BYTES // 3) and time.monotonic() < end:
            time.sleep(0.1)
    finally:
        writers = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
        if writers_too:
            for w in writers:
                os.kill(int(w), sig.SIGKILL)
        p.send_signal(sig.SIGKILL)
        p.wait(timeout=30)
        for w in writers:  # the writers finish the files on their own (or are gone)
            while os.path.exists(f"/proc/{w}") and "zombie" not in open(f"/proc/{w}/status").read().lower():
                time.sleep(0.05)
    return k, c


def _check_killed_log(tmp_path, k, c, summary: bool):
    log = read_log(k)
    assert ("recovered" not in log.meta) == summary
    if not summary:
        assert "the file ends without its summary" in log.meta["recovered"]
    assert log.t.size > 100 and np.all(np.diff(log.t) > 0)
    csv = read_log(c)
    n = min(log.t.size, csv.t.size)
    assert n > 100
    np.testing.assert_allclose(log.t[:n] - log.t[0], csv.t[:n] - csv.t[0], atol=1e-6)  # wall ns as float s
    for name in csv.signals:
        np.testing.assert_array_equal(log.signals[name][:n], csv.signals[name][:n], err_msg=name)
    r = subprocess.run([sys.executable, "-m", "plateflow", "plot", str(k), "-o", str(tmp_path / "k.png")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and (f"note: {k}: read " in r.stderr) != summary, r.stderr
    r = subprocess.run([sys.executable, "-m", "plateflow", "run", CONTROLLER, "--inputs", str(k), "--map",
                        "/X_est=X,/r=r,/joint_states=q", "--log", str(tmp_path / "rep.csv")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and ("the file ends without its summary" in r.stderr) != summary, r.stderr
    assert read_log(tmp_path / "rep.csv").t.size == pytest.approx((log.t[-1] - log.t[0]) * 30, abs=2)


def test_a_killed_run_s_log_is_finished_by_its_writer(tmp_path):
    """SIGKILL of the run: its log writers read to the end of the pipe and finish the files, so
    the MCAP has its summary; its rows equal the CSV's (row for row), it plots and replays."""
    k, c = _killed_run(tmp_path, writers_too=False)
    _check_killed_log(tmp_path, k, c, summary=True)


def test_a_log_whose_writer_died_reads_up_to_its_last_complete_chunk(tmp_path):
    """SIGKILL of the writers, then of the run (no summary, no footer, a chunk cut off): the log
    reads back through the record-by-record reader, as far as its last complete chunk; `plot`
    and the replay say how much they recovered."""
    k, c = _killed_run(tmp_path, writers_too=True)
    _check_killed_log(tmp_path, k, c, summary=False)


# --- the recordings' mutation survivors --------------------------------------------------------
def test_unset_zero_stamps_and_headerless_topics_replay_on_their_recording_times(tmp_path):
    """A header stamp of 0 is ROS's "unset": such a sample, like one of a message without a
    header (Float64MultiArray), is timed by when it was recorded."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from plateflow.runners.recordings.bagreplay import read_recording

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    t0 = 1_700_000_000 * 10**9
    with Writer(tmp_path / "rec", version=8, storage_plugin=StoragePlugin.MCAP) as w:
        p = w.add_connection("/p", "geometry_msgs/msg/PointStamped", typestore=ts)
        a = w.add_connection("/a", "std_msgs/msg/Float64MultiArray", typestore=ts)
        zero = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="plate")
        for i in range(4):
            rec = t0 + i * 100_000_000
            w.write(p, rec, ts.serialize_cdr(T["geometry_msgs/msg/PointStamped"](
                header=zero, point=T["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0)), "geometry_msgs/msg/PointStamped"))
            w.write(a, rec + 50_000_000, ts.serialize_cdr(T["std_msgs/msg/Float64MultiArray"](
                layout=T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0), data=np.array([10.0 * i])),
                "std_msgs/msg/Float64MultiArray"))
    rep = read_recording(tmp_path / "rec", "/p=meas,/a=u", {"meas": (2,), "u": ()}, {"meas": np.zeros(2), "u": np.zeros(())}, 0.05)
    assert rep.t.size == 8  # 0.35 s of recording at 20 Hz
    np.testing.assert_array_equal(rep.values["meas"][:, 0], [0, 0, 1, 1, 2, 2, 3, 3])
    # /a recorded 50 ms after each /p: at ticks 1, 3, 5, 7 (the default 0 before the first)
    np.testing.assert_array_equal(rep.values["u"], [0, 0, 0, 10, 10, 20, 20, 30])


def test_a_span_just_over_the_tick_limit_is_refused_with_its_stamps(tmp_path):
    """600 000 s at 30 Hz is 1.8e7 ticks, over MAX_TICKS (1e7); the stamps in the line are exact
    (the ball every other joint state: the joint states run last)."""
    from plateflow.runners.recordings.bagreplay import read_recording

    write_bag(tmp_path / "long", "mcap", UR, [1_500_000_000 + i * 200_000 * 10**9 for i in range(4)])
    with pytest.raises(ValueError, match=r"stamps span 600000 s \(/ball from 1\.500000 s, /joint_states to 600001\.500000 s\)"):
        read_recording(tmp_path / "long", "/joint_states=q,/ball=meas", {"q": (6,), "meas": (2,)},
                       {"q": np.zeros(6), "meas": np.zeros(2)}, 1 / 30)


def test_a_joint_state_into_an_input_that_is_not_six_joints_says_so(tmp_path):
    from plateflow.runners.recordings.bagreplay import read_recording

    write_bag(tmp_path / "ok", "mcap", UR, [10**18 + i * 10**7 for i in range(2)])
    with pytest.raises(ValueError, match=r"/joint_states sample 1: the joint state lacks joints for a 2-input"):
        read_recording(tmp_path / "ok", "/joint_states=meas", {"meas": (2,)}, {"meas": np.zeros(2)}, 0.01)


def test_a_truncated_payload_is_one_line_naming_the_sample(tmp_path):
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    from plateflow.runners.recordings.bagreplay import read_recording

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with open(tmp_path / "cut.mcap", "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("geometry_msgs/msg/PointStamped", "ros2msg",
                                ts.generate_msgdef("geometry_msgs/msg/PointStamped", ros_version=2)[0].encode())
        cid = w.register_channel("/p", "cdr", sid)
        w.add_message(cid, log_time=10**18, data=b"\x00\x01\x00\x00\x01", publish_time=10**18)
        w.finish()
    with pytest.raises(ValueError, match=r"cut\.mcap: /p sample 1: not a geometry_msgs/msg/PointStamped"):
        read_recording(tmp_path / "cut.mcap", "/p=meas", {"meas": (2,)}, {"meas": np.zeros(2)}, 0.01)


def test_a_signal_logs_as_the_message_its_shape_and_units_say():
    from plateflow.runners.recordings.rostopics import kind_of

    assert kind_of((6,), ["rad/s"] * 6) == "joint_speeds"
    assert kind_of((6,), ["rad/s"] * 3 + ["m"] * 3) == "array"  # not joint speeds
    assert kind_of((2,), ["m", "m"]) == "point" and kind_of((), ["1"]) == "scalar" and kind_of((1,), ["1"]) == "array"


def test_a_two_element_position_logs_as_a_point_at_z_zero(tmp_path):
    out = tmp_path / "m.mcap"
    assert main(["run", SIM, "--duration", "0.3", "--log", str(out), "--signals", "meas=camera.meas"]) == 0
    msgs = rosbags_read(out)[0]["/meas"]
    assert msgs and all(m.point.z == 0.0 for _, m in msgs)


def _protobuf_fields(data: bytes) -> dict[str, list[str]]:
    """{message name: field names by field number} of a protobuf FileDescriptorSet, read from its
    wire format (FileDescriptorSet.file = 1, FileDescriptorProto.message_type = 4,
    DescriptorProto.name = 1 and .field = 2, FieldDescriptorProto.name = 1 and .number = 3)."""

    def fields(buf):
        i, out = 0, []
        while i < len(buf):
            key, i = _varint(buf, i)
            kind = key & 7
            if kind == 0:
                value, i = _varint(buf, i)
            elif kind == 2:
                n, i = _varint(buf, i)
                value, i = buf[i:i + n], i + n
            else:
                n = 8 if kind == 1 else 4
                value, i = buf[i:i + n], i + n
            out.append((key >> 3, value))
        return out

    messages = {}
    for tag, file in fields(data):
        for tag2, msg in (f for f in fields(file) if tag == 1):
            if tag2 != 4:
                continue
            parts = fields(msg)
            name = next(v.decode() for t, v in parts if t == 1)
            numbered = []
            for t, fld in parts:
                if t == 2:
                    f = dict(fields(fld))
                    numbered.append((f[3], f[1].decode()))
            messages[name] = [n for _, n in sorted(numbered)]
    return messages


def _varint(buf, i):
    shift = value = 0
    while True:
        b = buf[i]
        i += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            return value, i


def test_the_scene_schema_has_foxglove_s_own_fields():
    """Each foxglove_msgs definition of the scene has the fields, in order, of the message of the
    same name in the protobuf schemas foxglove-sdk ships (SceneUpdate and all it holds), so
    Foxglove's 3D panel reads the ROS 2 scene as it reads its own."""
    import foxglove.messages

    from plateflow.runners.recordings import foxglove_msgs

    proto = _protobuf_fields(bytes(foxglove.messages.SceneUpdate.get_schema().data))
    assert {"SceneUpdate", "SceneEntity", "LinePrimitive", "CubePrimitive", "SpherePrimitive", "Color"} <= set(proto)
    for name, text in foxglove_msgs.DEFINITIONS.items():
        ours = [line.split()[1] for line in text.splitlines() if line and "=" not in line]
        assert ours == proto[name], name


def test_fixed_layouts_are_rosbags_bytes_for_any_values():
    """Every topic's fixed CDR layout, filled with random numbers and stamps, is byte-equal to
    rosbags serialising the same message, and decodes back to the numbers; a message of
    another layout (another joint count) is refused (None), not misread."""
    from plateflow.runners.recordings.rostopics import layouts, scene_layout, tf_layout, typestore

    store = typestore()
    rng = np.random.default_rng(1)
    T = store.types
    cases = [({"kind": k, "shape": s, "column": "c"}) for k, s in (("joints", [6]), ("joint_speeds", [6]), ("ball", [4]),
                                                                 ("point", [2]), ("point", [3]), ("rotation", [3, 3]),
                                                                 ("scalar", []), ("array", [3, 6]))]
    all_layouts = [lay for c in cases for lay, _ in layouts(store, c)] + [tf_layout(store), scene_layout(store, 7, True, True),
                                                                          scene_layout(store, 7, False, True)]
    for lay in all_layouts:
        for _ in range(5):
            f = rng.normal(size=lay.n_floats) * 10.0 ** rng.integers(-300, 300, size=lay.n_floats)
            ns = int(rng.integers(0, 2**31 * 10**9))
            raw = lay.encode_one(f, ns)
            msg = store.deserialize_cdr(raw, lay.msgtype)
            assert bytes(store.serialize_cdr(msg, lay.msgtype)) == raw, lay.msgtype
            floats, stamps = lay.decode(raw)
            np.testing.assert_array_equal(floats, f)
            assert list(stamps) == [ns] * lay.n_stamps
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="")
    five = T["sensor_msgs/msg/JointState"](header=header, name=["a"] * 5, position=np.zeros(5), velocity=np.zeros(0),
                                           effort=np.zeros(0))
    joints = layouts(store, cases[0])[0][0]
    assert joints.decode(bytes(store.serialize_cdr(five, "sensor_msgs/msg/JointState"))) is None
    # the same size, one constant byte off (a joint name, a sequence length, the encapsulation): not this layout
    raw = bytearray(joints.encode_one(np.arange(6.0), 5))
    offsets = [field[1] for field in joints.dtype.fields.values()]  # where the numbers are, 8 bytes each
    number = {at + i for at in offsets for i in range(8)}
    for at in [i for i in range(len(raw)) if i not in number][::7]:
        other = bytearray(raw)
        other[at] ^= 0x01
        assert joints.decode(bytes(other)) is None, at
    assert joints.decode(bytes(raw)) == ([float(x) for x in range(6)], [5])


def test_by_default_each_signal_is_logged_on_the_ticks_its_block_ran(tmp_path):
    """No --log-rate: the plant's X_true at 500 Hz, the controller's q_target at 30 Hz in the
    MCAP; the CSV has a row on each tick either ran (holding the other), which read_log gives
    back from either file."""
    csv, mcap = tmp_path / "d.csv", tmp_path / "d.mcap"
    assert main(["run", SIM, "--duration", "1", "--signals", "X_true,q_target", "--log", str(csv), "--log", str(mcap)]) == 0
    msgs = mcap_read(mcap)[0]
    x = np.array([s for s, _ in msgs["/X_true"]]) / 1e9
    u = np.array([s for s, _ in msgs["/q_target"]]) / 1e9
    np.testing.assert_allclose(x, np.arange(500) / 500, atol=1e-9)
    np.testing.assert_allclose(u, np.arange(30) / 30, atol=1e-9)
    t = read_log(csv).t
    np.testing.assert_allclose(t, np.union1d(np.round(np.arange(500) * 3), np.round(np.arange(30) * 50)) / 1500, atol=1e-12)
    assert_mcap_equals_csv(mcap, csv)
    a, b = read_log(csv), read_log(mcap)
    np.testing.assert_allclose(a.t, b.t, atol=1e-9, rtol=0)  # k dt against whole ns
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name])


def test_a_closed_loop_log_plots_with_the_run_s_own_scores(tmp_path, capsys):
    """`plot` of a closed-loop MCAP log finds the graph in the log's metadata and draws run
    --plot's figure: its scores (settling, overshoot, error) are the run's, computed again
    from the logged ball and reference (the tilt from the logged joints)."""
    from plateflow.runners.ballplate.plot import run_of_log

    log = tmp_path / "c.mcap"
    assert main(["run", SIM, "--duration", "4", "--log", str(log)]) == 0
    out = capsys.readouterr().out
    rec, size = run_of_log(read_log(log))
    assert rec.kind == "step" and size == 0.30
    scores = rec.scores()
    assert f"{scores['overshoot_pct']:.1f} %" in out and f"{scores['settling_s']:.2f} s" in out
    assert f"{scores['steady_state_error_m'] * 1e3:.2f} mm" in out


def test_the_shipped_foxglove_layout_is_current_and_names_topics_a_log_has(sim_logs):
    """examples/foxglove-layout.json is what runners.recordings.foxglove_layout generates, and every topic its
    panels read is in an MCAP log of the closed loop, with the field it plots."""
    from plateflow.runners.recordings.foxglove_layout import layout_json

    shipped = json.loads((ROOT / "examples" / "foxglove-layout.json").read_text())
    assert shipped == json.loads(layout_json())
    text = json.dumps(shipped)
    msgs = rosbags_read(sim_logs[1])[0]
    paths = re.findall(r'"value": "(/[^"]+)"', text) + [f"{t}." for t in re.findall(r'"(/scene)"', text)]
    assert len(paths) == 6
    for path in paths:
        topic, _, field = path.partition(".")
        assert topic in msgs, path
        value = msgs[topic][0][1]
        for f in filter(None, field.split(".")):
            value = getattr(value, f)
        assert field == "" or isinstance(value, float), path


def test_the_readmes_replay_line_runs_after_the_line_that_logs_the_run(tmp_path):
    """The README's tour in its own order, from an empty folder: the simulation line that writes
    run.mcap, then the replay line as written. The controller alone, fed the run's joints, ball
    estimate and reference, gives the run's own joint targets at every tick it ran, and no tick more."""
    import shlex

    readme = (ROOT / "README.md").read_text().splitlines()
    log_line = next(s.strip() for s in readme if s.strip().startswith("plateflow run") and "--log run.mcap" in s)
    replay_line = next(s.strip() for s in readme if "--inputs run.mcap" in s)
    for line in (log_line, replay_line):
        r = subprocess.run([sys.executable, "-m", "plateflow", *shlex.split(line)[1:]], cwd=tmp_path, capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0, f"{line}\n{r.stdout}\n{r.stderr}"
    live, replay = read_log(tmp_path / "run.mcap"), read_log(tmp_path / "replay.csv")
    assert replay.t.size == 300  # the 10 s run's own ticks, not one more for its last joint states
    # the live log's row at or just after each of the controller's 30 Hz ticks (its rows are the
    # 500 Hz joints' ticks, and the 30 Hz signals in them held: issue 42's stamps)
    at = np.searchsorted(live.t, replay.t[:300] - 1e-9)
    assert np.all((live.t[at] >= replay.t[:300] - 1e-9) & (live.t[at] < replay.t[:300] + 0.002))
    q_live = live.signals["q_target"][at]
    assert np.ptp(q_live[:, 3]) > 0.02
    np.testing.assert_array_equal(replay.signals["q_target"][:300], q_live)


@pytest.mark.parametrize("clock", ["live", "realtime", "simulated"])
def test_a_run_killed_in_its_first_seconds_leaves_its_log(tmp_path, clock):
    """SIGKILL 1.5 s into a --live run (a simulation paced to real time), into a --realtime one
    and into a simulated one (not paced: 1.5 s of wall time is some 30 s simulated): its rows
    went down the pipe at least every FLUSH_S of wall time (SIM_FLUSH_S simulated), and the
    writer, outliving the run, finished the file with the rows up to the kill (less that and the
    kill's own scheduling). Before, a --live run sent its rows in 4096-row batches (7.9 s of this
    loop), and such a kill left no file at all."""
    import signal as sig

    k = tmp_path / "k.mcap"
    extra = {"live": ["--live", "--live-port", "0"], "realtime": ["--realtime"], "simulated": ["--jit", "off"]}[clock]
    p = subprocess.Popen([sys.executable, "-m", "plateflow", "run", SIM, *extra, "--duration", "3000", "--log", str(k)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        if clock == "simulated":  # no line before the loop: the log's file, opened with the plan before it
            while not k.exists():
                time.sleep(0.01)
        else:
            for line in p.stderr:  # the run loop starts after this line
                if line.startswith("live:" if clock == "live" else "plateflow: running"):
                    break
        time.sleep(1.5)
    finally:
        writers = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
        p.send_signal(sig.SIGKILL)
        p.wait(timeout=30)
        for w in writers:
            while os.path.exists(f"/proc/{w}") and "zombie" not in open(f"/proc/{w}/status").read().lower():
                time.sleep(0.05)
    log = read_log(k)
    span = log.t[-1] - log.t[0]  # a wall-clock log is stamped on the wall clock
    if clock == "simulated":
        assert log.t.size > 0 and span >= 2.0, span  # of the 3000 s asked, the seconds the loop got through
    else:
        assert log.t.size > 0 and 1.5 - 0.25 - 0.5 <= span <= 1.5 + 1.0, span  # 0.5 s: the kill's own scheduling


def test_the_scene_is_on_the_30_hz_tick_and_shows_the_plant_as_last_logged(tmp_path):
    """A default MCAP log of the closed loop (1500 Hz schedule, the plant at 500 Hz, the
    controller at 30 Hz): /tf, /plate/tilt and /scene stamped at k/30 s exactly, the controller's
    own ticks (before: every 34 ms, the 500 Hz rows' nearest), and /tf's plate -> ball the true
    ball as /X_true last gave it at or before that stamp."""
    assert main(["run", str(ROOT / "graphs" / "sim_closed_loop.yaml"), "--duration", "2", "--log",
                 str(tmp_path / "run.mcap")]) == 0
    msgs = rosbags_read(tmp_path / "run.mcap")[0]
    for topic in ("/tf", "/plate/tilt", "/scene", "/q_target"):
        stamps = np.array([s for s, _ in msgs[topic]], dtype=np.int64)
        np.testing.assert_array_equal(stamps, np.round(np.arange(60) * 1e9 / 30).astype(np.int64), err_msg=topic)
    ball_t = np.array([s for s, _ in msgs["/X_true"]])
    ball = np.array([[m.point.x, m.point.y] for _, m in msgs["/X_true"]])
    for s, m in msgs["/tf"]:
        b = m.transforms[1].transform.translation
        np.testing.assert_array_equal([b.x, b.y], ball[np.searchsorted(ball_t, s, side="right") - 1])
    assert np.abs(ball).max() > 1e-3
