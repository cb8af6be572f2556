"""sensor_msgs/JointState over DDS: the driver's /joint_states read by name, and (for the robot
emulator) published."""

import logging
import math
import time
from math import isfinite
from operator import itemgetter

import numpy as np

from plateflow.blocks.control.kinematics import Q_HOME, UR_JOINTS
from plateflow.blocks.core import Block, Param, Port, State, register

from . import dds
from .fastmsg import Decoder, JointStateEncoder
from .messages import message

MSG = "sensor_msgs/msg/JointState"
log = logging.getLogger("plateflow.ros2")


def stamp_problem(stamp: float, previous: float, tolerance: float) -> str | None:
    """Why a sample's header stamp (s since the epoch; 0: unstamped) cannot be believed: more
    than `tolerance` ahead of this machine's clock, or not after the previous sample's."""
    if stamp <= 0.0:
        return None
    ahead = stamp - time.time()
    if ahead > tolerance:
        return f"header stamp {ahead:.3f} s ahead of this machine's clock (stamp_tolerance {tolerance:g} s)"
    if previous > 0.0 and stamp <= previous:
        return f"header stamp {(stamp - previous) * 1e3:+.1f} ms from the previous sample's (not increasing)"
    return None


@register("ros2_joint_states")
class JointStateSource(Block):
    """q and qdot of the named joints from the newest valid JointState on `topic`.

    The driver does not keep a fixed joint order: joints are matched by name. A sample is
    rejected (counted, one log line per episode) when it lacks one of the joints, names a joint
    twice, has a non-finite value, is stamped more than `stamp_tolerance` ahead of this
    machine's clock or not after the last sample's stamp (such a sample is then not used for
    anything, staleness and plausibility included), or is implausible: some joint moved faster
    than `plausible_speed` since the last accepted sample (by header stamps; by arrival where
    the driver does not stamp). A glitch of several samples is rejected whole; an offset that
    stays becomes plausible once plausible_speed x the time since the last accepted sample
    covers it, and the gate (holding meanwhile on the samples' age) then faults on it. A missing velocity reads as 0. `age` counts from the arrival of
    the last valid sample (monotonic; the earliest it can have arrived, dds.Arrivals: never
    understated, at most a tick over), or with `age_from: stamp` from its header
    stamp (the driver's and this machine's clocks synchronised); inf before the first. Until
    the first sample q is q0, and a line each second says what it waits for.
    """

    outputs = (
        Port("q", (6,), "rad", "joint positions, in `joints` order"),
        Port("qdot", (6,), "rad/s", "joint velocities"),
        Port("age", (), "s", "time since the last valid sample arrived"),
    )
    params = (
        Param("topic", "str", "/joint_states", "ROS topic"),
        Param("joints", "str", ",".join(UR_JOINTS), "joint names, comma-separated, in the order of q"),
        Param("q0", "vector", list(Q_HOME), "q before the first sample (rad)", size=6),
        Param("plausible_speed", "float", 1.5 * math.pi, "a joint implied faster than this is a bad sample (rad/s)",
              lo=0.0, open_lo=True),
        Param("age_from", "str", "arrival", "age from each sample's arrival, or from its header stamp",
              choices=("arrival", "stamp")),
        Param("stamp_tolerance", "float", 0.1, "a sample stamped further ahead of this machine's clock is rejected (s)",
              lo=0.0, open_lo=True),
    )
    state = (State("t_fresh", (), "s", abstract=True), State("received", (), "1", abstract=True),
             State("rejected", (), "1", abstract=True))

    def setup(self):
        self._names = [n.strip() for n in self.joints.split(",")]
        if len(self._names) != 6 or len(set(self._names)) != 6:
            raise ValueError(f"joints: expected 6 different names, got {self._names}")
        self._reader = None
        self._arrivals = dds.Arrivals()
        self._decode = None

    def reset(self):
        self.q, self.qd = np.array(self.q0, float), np.zeros(6)
        self.t_fresh = -math.inf
        self.received = self.rejected = 0.0
        self._why = None
        self._bad = 0  # samples rejected in the current episode
        self._good = None  # (q, stamp, arrival) of the last accepted sample: plausibility's reference
        self._stamp = 0.0  # the stamp of the last sample whose stamp was believed, accepted or not
        self._names_seen, self._order_seen, self._names_list = None, None, None
        self._holds, self._getters = None, None  # the layout last read by its numbers (_read)
        self._next_wait_line = -math.inf

    def activate(self):
        if self._reader is None:
            self._reader = dds.reader(self.topic, MSG)
            self._arrivals = dds.Arrivals()
            self._decode = Decoder(MSG, message(MSG))

    def deactivate(self):
        dds.close(self._reader)
        self._reader = None

    def _order(self, names) -> list[int] | str:
        """Where each of `joints` is in a sample naming `names` (a driver keeps its own order), or
        why the names do not do; kept for the names seen last, which a driver does not change."""
        if names is self._names_list:  # the decoder's light messages share their names list
            return self._order_seen
        key = tuple(names)
        if key != self._names_seen:
            if len(set(key)) != len(key):
                twice = next(n for n in key if key.count(n) > 1)
                order = f"joint {twice} named twice"
            else:
                index = {n: i for i, n in enumerate(key)}
                missing = [n for n in self._names if n not in index]
                order = f"joint {missing[0]} missing" if missing else [index[n] for n in self._names]
            self._names_seen, self._order_seen = key, order
        self._names_list = names if type(names) is list else None
        return self._order_seen

    def _parse(self, m, arrived):
        """A decoded sample's q, qdot and stamp (_check), or why it is rejected."""
        order = self._order(m.name)
        if isinstance(order, str):
            return order
        pos, vel = m.position, m.velocity
        try:
            q = [float(pos[i]) for i in order]
        except IndexError:
            return "fewer positions than names"
        n_v = len(vel)
        qd = [float(vel[i]) if i < n_v else 0.0 for i in order]
        return self._check(q, qd, dds.stamp_s(m.header), arrived)

    def _read(self, raw, arrived):
        """_parse's verdict on a raw sample: by its numbers where it is of a layout the decoder
        learnt (Decoder.numbers, then _getters_for's getters: no message built; at 30 Hz, where
        every tick finds this code cold, the block went 120-130 -> 70-83 us), else decoded and
        parsed; None for a sample that does not decode (counted)."""
        known = self._decode.numbers(raw)
        if known is None:
            msgs = dds.decoded(self, self._reader, [raw], self._decode)
            return self._parse(msgs[0], arrived) if msgs else None
        holds, layout, v = known
        if holds is not self._holds:
            self._holds, self._getters = holds, self._getters_for(holds, layout)
        if isinstance(self._getters, str):
            return self._getters
        get_q, get_qd, at = self._getters
        return self._check(get_q(v), get_qd(v), v[at] + 1e-9 * v[at + 1], arrived)  # dds.stamp_s

    def _getters_for(self, holds, layout):
        """(q, qdot, the stamp's sec) from a layout's values, in `joints` order, as _parse reads
        them from its message; or why its samples are rejected."""
        order = self._order(holds.name)
        if isinstance(order, str):
            return order
        if max(order) >= holds.n_position:
            return "fewer positions than names"
        at = layout.float_at
        get_q = itemgetter(*[at[i] for i in order])
        if max(order) < holds.n_velocity:
            get_qd = itemgetter(*[at[holds.n_position + i] for i in order])
        else:  # a missing velocity reads as 0
            ks = [at[holds.n_position + i] if i < holds.n_velocity else None for i in order]

            def get_qd(v):
                return [0.0 if k is None else v[k] for k in ks]
        return get_q, get_qd, layout.stamp_at[0]

    def _check(self, q, qd, stamp, arrived):
        """(q, qdot, stamp) of a sample of six joints in `joints` order, or why it is rejected."""
        if not isfinite(sum(q) + sum(qd)):  # a NaN or an inf makes the sum one (so does a sum past 1e308)
            return "non-finite value"
        bad = stamp_problem(stamp, self._stamp, self.stamp_tolerance)
        if bad:
            return bad
        self._stamp = stamp
        prev = self._good
        if prev is not None:
            if stamp > 0.0 and prev[1] > 0.0:
                dt = stamp - prev[1]
            else:  # unstamped: arrival times, never less than a tick (so a slow reader never over-rejects)
                dt = max(arrived - prev[2], self.dt)
            step = [abs(a - b) for a, b in zip(q, prev[0])]
            if max(step) > self.plausible_speed * dt:
                j = step.index(max(step))
                return (f"{self._names[j]} moved {step[j]:.3f} rad in {dt * 1e3:.1f} ms "
                        f"({step[j] / dt:.0f} rad/s > plausible {self.plausible_speed:.2f} rad/s)")
        self._good = (q, stamp, arrived)
        return np.array(q), np.array(qd), stamp

    def output(self):
        arrived = self._arrivals.taken()
        for raw in dds.take_raw(self, self._reader):
            got = self._read(raw, arrived)
            if got is None:
                continue
            if isinstance(got, str):
                self.rejected += 1
                self._bad += 1
                if got != self._why:
                    self._why = got
                    log.warning("%s on %s: %s (sample rejected; the gate holds while no good one arrives)",
                                self.name, self.topic, got)
                continue
            if self._bad:
                log.warning("%s on %s: good samples again after %d rejected", self.name, self.topic, self._bad)
                self._bad, self._why = 0, None
            self.q, self.qd, stamp = got
            self.t_fresh = arrived if self.age_from == "arrival" else time.monotonic() - (time.time() - stamp)
            self.received += 1
        now = time.monotonic()
        if not self.received and self._reader is not None and now >= self._next_wait_line:
            self._next_wait_line = now + 1.0
            log.warning("%s: waiting for joint states on %s (DDS topic %s, ROS_DOMAIN_ID %d): %d publishers matched",
                        self.name, self.topic, dds.dds_topic_name(self.topic), dds.domain_id(),
                        dds.publishers(self._reader))
        return self.q, self.qd, now - self.t_fresh

    def traffic(self):
        return {"in": int(self.received), "rejected": int(self.rejected)}


@register("ros2_joint_states_pub")
class JointStatePublisher(Block):
    """Publishes q, qdot as a JointState on `topic` every tick (the robot emulator's driver side),
    joint names in a rotated order: a reader must match them by name.

    `fault` plays a misbehaving driver, for the runner's tests, from `fault_after` s after the
    first command arrived (input `commanded`, the count of commands received), on joint
    `fault_joint` (default wrist_1): `jump` puts it 1 rad off for 20 ms every 0.53 s (a glitch
    shorter than a 30 Hz reader's period, at an interval that is no multiple of it, so such a
    reader meets it once a time); `offset` reports it 1 rad off from then on (a wrong driver);
    `bias` reports it `fault_value` rad off (a miscalibrated joint); `drift` adds `fault_value`
    rad/s of bias; `freeze` reports the pose of that moment from then on (an arm that stopped,
    its states still flowing); `future_stamp` sends samples stamped 1000 s ahead with the
    joint 0.2 rad off for 50 ms (a 30 Hz reader, which keeps only the newest, meets one);
    `duplicate` names it twice, the second one 1 rad off; `silent` publishes nothing.
    """

    inputs = (Port("q", (6,), "rad"), Port("qdot", (6,), "rad/s"), Port("commanded", (), "1", "commands received so far"))
    params = (
        Param("topic", "str", "/joint_states", "ROS topic"),
        Param("joints", "str", ",".join(UR_JOINTS), "joint names, comma-separated"),
        Param("rotate", "int", 2, "publish the joints starting at this index (the driver's order is not fixed)", lo=0),
        Param("fault", "str", "none", "a driver fault to play",
              choices=("none", "jump", "offset", "bias", "drift", "freeze", "future_stamp", "duplicate", "silent")),
        Param("fault_after", "float", 0.0, "when the fault starts (s after the first command; silent: from the start)",
              lo=0.0),
        Param("fault_joint", "int", 3, "the joint the fault plays on (index in UR order; 3: wrist_1)", lo=0, hi=5),
        Param("fault_value", "float", 0.1, "bias: rad; drift: rad/s"),
    )
    state = (State("sent", (), "1", abstract=True), State("t", (), "s", abstract=True))

    def setup(self):
        names = [n.strip() for n in self.joints.split(",")]
        k = self.rotate % len(names)
        self._order = list(range(k, len(names))) + list(range(k))
        self._names = [names[i] for i in self._order]
        self._glitch_every = max(1, round(0.53 / self.dt))
        self._glitch_for = max(1, round(0.02 / self.dt))
        self._writer = None

    def reset(self):
        self.sent = 0.0
        self.t = 0.0
        self._frozen = None

    def activate(self):
        if self._writer is None:
            self._writer = dds.writer(self.topic, MSG, dds.STATE_QOS)
            self._encode = JointStateEncoder(self._names)
            self._msg, self._header, self._time = message(MSG), message("std_msgs/msg/Header"), \
                message("builtin_interfaces/msg/Time")

    def deactivate(self):
        dds.close(self._writer)
        self._writer = None

    def _faulty(self, names, q, qd):
        """Names, positions and velocities as the faulty driver sends them (None: nothing), and
        the stamp's offset from now (s)."""
        fault, w = self.fault, self._order.index(self.fault_joint)
        off = {"offset": 1.0, "bias": self.fault_value, "drift": self.fault_value * (self.t - self.fault_after)}.get(fault)
        if fault == "jump" and int(self.sent) % self._glitch_every < self._glitch_for:
            off = 1.0
        if fault == "silent":
            return None
        if fault == "freeze":
            if self._frozen is None:
                self._frozen = list(q)
            return names, self._frozen, [0.0] * len(q), 0.0
        if fault == "future_stamp" and self.t <= self.fault_after + 0.05:  # 50 ms of them: a 30 Hz reader meets one
            return names, q[:w] + [q[w] + 0.2] + q[w + 1:], qd, 1000.0
        if off is not None:
            q = q[:w] + [q[w] + off] + q[w + 1:]
        elif fault == "duplicate":
            names, q, qd = names + [names[w]], q + [q[w] + 1.0], qd + [qd[w]]
        return names, q, qd, 0.0

    def output(self, q, qdot, commanded):
        if commanded:
            self.t += self.dt
        if self._writer is None:
            return
        now = time.time()
        q, qd = q.tolist(), qdot.tolist()
        names, pos, vel = self._names, [q[i] for i in self._order], [qd[i] for i in self._order]
        if self.fault == "silent" or (self.fault != "none" and commanded and self.t > self.fault_after):
            faulty = self._faulty(names, pos, vel)
            if faulty is None:
                return
            names, pos, vel, ahead = faulty
            now += ahead
        sec = int(now)
        nsec = int((now - sec) * 1e9)
        if names is self._names:  # the driver's own layout: its bytes by offset (fastmsg), 0.4 ms a sample less
            dds.write_raw(self._writer, self._encode(pos, vel, sec * 1_000_000_000 + nsec))
        else:
            self._writer.write(self._msg(
                header=self._header(stamp=self._time(sec=sec, nanosec=nsec), frame_id=""),
                name=names, position=pos, velocity=vel, effort=[]))
        self.sent += 1

    def traffic(self):
        return {"out": int(self.sent)}
