"""A run shown while it runs: a Foxglove WebSocket server (the foxglove-sdk package).

Channels (JSON): each logged signal on its topic (as in an MCAP log: /X_true, /ctl/pid_x/u) as
{"t": s, "value": [...]}; and /scene, a foxglove.SceneUpdate in frame `world`: the arm as lines
through its joint origins (forward kinematics of the URDF by pinocchio, from the measured
joints), the plate (a 0.30 m square, 5 mm thick, at its pose), the ball and the target. The
scene comes from the graph's own blocks: joints from `arm_firmware` or `ros2_joint_states`, the
ball from `ball_on_plate` (else `ball_estimator`), the target from `reference`, the plate mount
from `kinematics` or `plate_motion`; a controller graph without them shows its inputs q, X and r.

Publishing runs in the tick's slack (an observer at `rate` Hz, 30 by default): a few hundred
microseconds of work per publish, never between a deadline and its tick. Connect Foxglove to
ws://HOST:PORT (open connection, Foxglove WebSocket).
"""

from __future__ import annotations

import numpy as np

from plateflow.graph import Graph

from .mcaplog import topic_name

PLATE_SIZE, PLATE_THICKNESS, BALL_RADIUS = 0.30, 0.005, 0.02


def _first(graph: Graph, types: tuple[str, ...], port: str, fallback: str) -> str | None:
    """The first block of these types' output `port`, else the graph input `fallback` (a controller graph's q, X, r)."""
    for t in types:
        for b in graph.sched.blocks:
            if b.type_name == t:
                return f"{b.name}.{port}"
    return fallback if fallback in graph.input_specs else None


class LiveView:
    """Serve the run on ws://host:port; `observer()` publishes the current values."""

    def __init__(self, graph: Graph, columns: list[tuple[str, str]], host: str = "127.0.0.1", port: int = 8765):
        import foxglove
        import foxglove.messages
        import pinocchio as pin
        from foxglove.channels import SceneUpdateChannel

        from plateflow.blocks.control.kinematics import load_arm

        self._pin, self._m = pin, foxglove.messages  # imported here, not at the first publish inside a tick's slack
        self.server = foxglove.start_server(name=f"plateflow {graph.name}", host=host, port=port)
        self.port = self.server.port
        self._signals = [(foxglove.Channel(topic_name(col), message_encoding="json"), graph.reader(sig))
                         for col, sig in columns]
        self._scene = SceneUpdateChannel("/scene")
        q = _first(graph, ("arm_firmware", "ros2_joint_states"), "q", "q")
        ball = _first(graph, ("ball_on_plate", "ball_estimator"), "X", "X")
        target = _first(graph, ("reference",), "r", "r")
        mount = next((b for b in graph.sched.blocks if b.type_name in ("kinematics", "plate_motion")), None)
        self._q = graph.reader(q) if q else None
        self._ball = graph.reader(ball) if ball else None
        self._target = graph.reader(target) if target else None
        kw = {} if mount is None else {"plate_offset": mount.plate_offset, "plate_rpy": mount.plate_rpy}
        self._model, self._plate = load_arm(**kw)
        self._data = self._model.createData()
        self._dt = graph.dt

    def observer(self, every: int):
        return every, self.publish

    def publish(self, k: int) -> None:
        t = k * self._dt
        ns = round(t * 1e9)
        for channel, read in self._signals:
            channel.log({"t": t, "value": np.ravel(read()).tolist()}, log_time=ns)
        if self._q is not None:
            self._scene.log(self._scene_update(ns), log_time=ns)

    def _scene_update(self, ns: int):
        m, pin, model, data = self._m, self._pin, self._model, self._data
        Point3, Pose, Quaternion, SceneEntity, Vector3 = m.Point3, m.Pose, m.Quaternion, m.SceneEntity, m.Vector3
        pin, model, data = self._pin, self._model, self._data
        pin.framesForwardKinematics(model, data, np.asarray(self._q(), float))
        stamp = m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)
        plate = data.oMf[self._plate]

        def pose(M):
            x, y, z, w = pin.Quaternion(M.rotation).coeffs().tolist()
            p = M.translation.tolist()
            return Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=x, y=y, z=z, w=w))

        def at(x, y):  # a point on the plate (ball centre height) in the world
            return pin.SE3(np.eye(3), np.array([x, y, BALL_RADIUS + PLATE_THICKNESS / 2]))

        points = [Point3(x=p[0], y=p[1], z=p[2]) for p in (data.oMi[j].translation.tolist() for j in range(1, model.njoints))]
        points.append(Point3(**dict(zip("xyz", plate.translation.tolist()))))
        entities = [
            SceneEntity(timestamp=stamp, frame_id="world", id="arm",
                        lines=[m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, thickness=0.03, scale_invariant=False,
                                             points=points, color=m.Color(r=0.6, g=0.6, b=0.65, a=1.0))]),
            SceneEntity(timestamp=stamp, frame_id="world", id="plate",
                        cubes=[m.CubePrimitive(pose=pose(plate), size=Vector3(x=PLATE_SIZE, y=PLATE_SIZE, z=PLATE_THICKNESS),
                                             color=m.Color(r=0.85, g=0.85, b=0.8, a=0.9))]),
        ]
        for name, read, radius, color in (("ball", self._ball, BALL_RADIUS, m.Color(r=0.9, g=0.4, b=0.1, a=1.0)),
                                          ("target", self._target, 0.006, m.Color(r=0.1, g=0.7, b=0.2, a=1.0))):
            if read is not None:
                x, y = np.asarray(read(), float)[:2].tolist()
                entities.append(SceneEntity(timestamp=stamp, frame_id="world", id=name, spheres=[m.SpherePrimitive(
                    pose=pose(plate * at(x, y)), size=Vector3(x=2 * radius, y=2 * radius, z=2 * radius), color=color)]))
        return m.SceneUpdate(entities=entities)

    def close(self) -> None:
        self.server.stop()
