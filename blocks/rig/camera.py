"""Sensor: a camera and tracker sampling the ball position with latency, noise and dropouts."""

import numpy as np

from plateflow.blocks.core import Block, Param, Port, State, register


@register("camera")
class Camera(Block):
    """Each of its ticks (its rate is the frame rate) the camera captures the true position
    (x, y) plus Gaussian noise; the tracker delivers it `latency` s later, rounded to whole
    frames and at least one (a frame captured at tick k is seen by the graph at tick k + 1). A
    dropped frame (probability `dropout`) delivers nothing: `meas` holds and `seq`,
    the count of delivered frames, does not advance. Outputs depend on state only.
    """

    inputs = (Port("X", (4,), ("m", "m", "m/s", "m/s"), "true ball state in {P}"),)
    outputs = (
        Port("meas", (2,), "m", "last delivered position"),
        Port("seq", (), "1", "number of frames delivered so far"),
    )
    params = (
        Param("latency", "float", 0.033, "capture to delivery (s), rounded to whole frames", lo=0.0, hi=10.0),
        Param("noise", "float", 0.001, "position noise standard deviation (m)", lo=0.0),
        Param("dropout", "float", 0.0, "probability that a frame is lost", lo=0.0, hi=1.0),
        Param("seed", "int", 0, "random seed (same seed, same noise)", lo=0),
    )
    # frames: a shift register, oldest first (a fixed layout: see blocks/delay.py)
    state = (State("frames", "frames_shape", "m"), State("last", (2,), "m"),
             State("count", (), "1", abstract=True), State("due", (), "1", abstract=True))
    feedthrough = {"meas": (), "seq": ()}
    stochastic = ("noise", "dropout")

    def setup(self):
        self.frames_shape = [max(1, round(self.latency / self.dt)), 3]  # x, y, kept?

    def reset(self):
        self._rng = np.random.default_rng(self.seed)
        self.frames = np.zeros(self.frames_shape)
        self.last = np.zeros(2)
        self.count = 0.0
        self.due = 0.0  # frames captured so far (no delivery before the first capture is due)

    def output(self):
        return self.last.copy(), self.count

    def update(self, X):
        n = len(self.frames)
        kept = self._rng.random() >= self.dropout
        noise = self._rng.normal(0.0, self.noise, 2)
        f = self.frames
        f[:-1] = f[1:]
        f[-1] = (X[0] + noise[0], X[1] + noise[1], 1.0 if kept else 0.0)
        self.due += 1.0
        oldest = f[0]  # captured n - 1 updates ago: seen n ticks after capture
        if self.due >= n and oldest[2]:
            self.last = oldest[:2].copy()
            self.count += 1.0
