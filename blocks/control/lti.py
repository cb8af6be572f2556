"""A linear time-invariant plant or filter given by its state-space matrices."""

import numpy as np

from plateflow.blocks.core import Block, Param, Port, State, register


@register("lti")
class LTI(Block):
    """x+ = Ad x + Bd u, y = C x + D u. With `continuous: true`, (A, B) describe x' = A x + B u
    and are discretised exactly under a zero-order hold at the block's period:
    Ad = e^(A dt), Bd = int_0^dt e^(A s) ds B (C and D are the same in both times).

    Without D (or with D = 0) the block is strictly proper: y depends on the state only, so it
    closes feedback loops. A non-zero D feeds u straight through (a lead filter, a PI in one
    block); then y depends on this tick's u and the block cannot break a loop. An empty A
    ([]) is a static gain y = D u. The units of u and y are parameters.
    """

    inputs = (Port("u", "u_shape", "$u_unit", "input (a scalar when B has one column)"),)
    outputs = (Port("y", "y_shape", "$y_unit", "output (a scalar when C has one row)"),)
    params = (
        Param("A", "matrix", [[0.0]], "state matrix (n x n)"),
        Param("B", "matrix", [[1.0]], "input matrix (n x m)"),
        Param("C", "matrix", [[1.0]], "output matrix (p x n)"),
        Param("D", "matrix", [[0.0]], "feedthrough matrix (p x m); non-zero: y reads this tick's u"),
        Param("continuous", "bool", True, "A, B continuous-time (discretised by ZOH) or already discrete"),
        Param("x0", "vector", [], "initial state ([] for zeros)"),
        Param("u_unit", "unit", "*", "unit of u, or one per element (* accepts any)"),
        Param("y_unit", "unit", "1", "unit of y, or one per element"),
    )
    state = (State("x", ("n",), "*"),)
    feedthrough = {"y": ()}

    def setup(self):
        D = np.atleast_2d(np.asarray(self.D, float))
        if np.asarray(self.A).size == 0:  # a static gain: no state
            A, B = np.zeros((0, 0)), np.zeros((0, D.shape[1]))
            C = np.zeros((D.shape[0], 0))
        else:
            A, B, C = (np.atleast_2d(np.asarray(M, float)) for M in (self.A, self.B, self.C))
        n = A.shape[0]
        if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
            raise ValueError(f"A {list(A.shape)}, B {list(B.shape)}, C {list(C.shape)}: expected A n x n, "
                             "B n x m and C p x n")
        m, p = B.shape[1], C.shape[0]
        if not D.any() and D.shape == (1, 1):
            D = np.zeros((p, m))
        if D.shape != (p, m):
            raise ValueError(f"D {list(D.shape)}: expected p x m = {[p, m]}")
        if len(self.x0) not in (0, n):
            raise ValueError(f"x0 has {len(self.x0)} elements, expected {n} (or none)")
        self.n, self.m, self.p = n, m, p
        self.u_shape = [] if self.m == 1 else [self.m]
        self.y_shape = [] if self.p == 1 else [self.p]
        if self.continuous and n:  # exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]
            from scipy.linalg import expm

            M = np.zeros((n + self.m, n + self.m))
            M[:n, :n], M[:n, n:] = A, B
            E = expm(M * self.dt)
            A, B = E[:n, :n], E[:n, n:]
        self._Ad, self._Bd, self._C, self._D = A, B, C, D
        if D.any():
            self.feedthrough = {"y": ("u",)}
            self.output = self._output_direct
        if n == 0:
            self.update = None

    def reset(self):
        self.x = np.array(self.x0, float) if len(self.x0) else np.zeros(self.n)

    def output(self):
        y = self._C @ self.x
        return float(y[0]) if self.p == 1 else y

    def _output_direct(self, u):
        y = self._C @ self.x + self._D @ np.atleast_1d(u)
        return float(y[0]) if self.p == 1 else y

    def update(self, u):
        self.x = self._Ad @ self.x + self._Bd @ np.atleast_1d(u)
