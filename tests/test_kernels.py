"""The compiled (numba) paths of the plant, firmware, estimator, controller and gate blocks against
their Python paths, the straightforward implementations; the run loop's stepping over idle ticks
against ticking every one."""

import argparse
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from test_ball_on_plate import carried, two_axis_motion

import plateflow
from plateflow.registry import block_class
from plateflow.runners.ballplate.scenario import BallRun
from plateflow.runners.fixedrate.clock import SimClock
from plateflow.runners.fixedrate.run import COMPILE_FROM_S, run


def pair(type_name, dt, **params):
    """The same block twice, Python and compiled."""
    out = []
    for compiled in (False, True):
        b = block_class(type_name)(type_name, dt, **params)
        b.compiled = compiled
        b.configure()
        out.append(b)
    return out


@pytest.mark.parametrize("inertia", ["solid", "shell"])
def test_the_compiled_ball_follows_the_python_ball_to_the_edge_and_stops_there(inertia):
    py, jit = pair("ball_on_plate", 0.002, inertia=inertia, size=0.30, damping=0.1,
                   x0=[0.03, -0.02, 0.05, 0.08], spin0=2.0)
    motion = carried(two_axis_motion(A=0.15, f=1.5, phase=1.0, B=0.1))
    Xp, Xj = [], []
    for k in range(3000):  # 6 s: the brisk tilt throws the ball off the plate
        R, w, a, a_O = motion(k * 0.002)
        py.update(R, w, a, a_O)
        jit.update(R, w, a, a_O)
        Xp.append(py.output())
        Xj.append(jit.output())
    assert py.on == 0.0, "the test motion should throw the ball off"
    assert [o for _, o in Xp] == [o for _, o in Xj]
    np.testing.assert_allclose(np.array([x for x, _ in Xj]), np.array([x for x, _ in Xp]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(jit.s, py.s, rtol=0, atol=1e-12)


def test_the_ball_takes_its_inputs_in_any_array_layout():
    """A Fortran-order rotation and integer vectors give what C-order float64 ones give."""
    py, jit = pair("ball_on_plate", 0.002, x0=[0.01, 0.0, 0.0, 0.0])
    R = pin.exp3(np.array([0.05, -0.08, 0.3]))
    w, a, a_O = np.array([1, 0, 0]), np.array([0, 2, 0]), np.array([0, 1, 3])
    for _ in range(50):
        py.update(R, w.astype(float), a.astype(float), a_O.astype(float))
        jit.update(np.asfortranarray(R), w, a, a_O)
    np.testing.assert_allclose(jit.s, py.s, rtol=0, atol=1e-12)
    assert not np.array_equal(py.s, [0.01, 0, 0, 0, 0])


def test_the_compiled_servo_matches_the_python_servo_through_its_limits():
    py, jit = pair("arm_firmware", 0.002, lookahead=0.0, v_max=1.0, a_max=20.0)
    rng = np.random.default_rng(3)
    q0 = np.array(py.q0)
    target = q0.copy()
    limits = set()
    for k in range(2000):
        if k % 17 == 0:  # a new target every 34 ms, some far enough to hit the speed and acceleration limits
            target = q0 + rng.normal(0.0, 0.3, 6) * (rng.random(6) < 0.7)  # some joints held
        if k == 900:
            target = np.full(6, np.nan)  # refused: the set-point holds
        if k % 17 == 0:
            target = target.copy()  # a new array, as the controller streams
        py.update(target)
        jit.update(target)
        for a, b in zip(py.output(), jit.output()):
            np.testing.assert_array_equal(a, b)
        limits.add(py.saturation(target))
    assert {"joint speed limit 1 rad/s", "joint acceleration limit 20 rad/s^2"} <= {x for s in limits if s for x in s.split("; ")}


@pytest.mark.parametrize("tilt_rate", [False, True])
def test_the_compiled_estimator_matches_the_python_estimator_with_gaps_in_the_frames(tilt_rate):
    py, jit = pair("ball_estimator", 1 / 30, latency=0.033, noise=0.001, q_acc=2e-4, tilt_rate=tilt_rate)
    rng = np.random.default_rng(5)
    seq = 0.0
    meas = np.zeros(2)
    for k in range(600):
        R = pin.exp3(np.array([0.1 * np.sin(0.7 * k / 30), 0.08 * np.cos(1.1 * k / 30), 0.0]))
        if k > 3 and rng.random() > 0.2 and not 300 <= k < 320:  # dropouts, and a 0.67 s gap (lost)
            seq += 1.0
            meas = np.array([0.05 * np.sin(k / 20), 0.04 * np.cos(k / 25)]) + rng.normal(0, 0.001, 2)
        rate = (np.hstack([np.eye(3), np.zeros((3, 3))]), np.array([0.07 * np.cos(0.7 * k / 30), -0.09, 0, 0, 0, 0])) \
            if tilt_rate else ()
        (Xp, lp), (Xj, lj) = py.output(meas, seq, R, *rate), jit.output(meas, seq, R, *rate)
        np.testing.assert_allclose(Xj, Xp, rtol=0, atol=1e-12)
        assert lp == lj
    assert py.seq_seen == seq


@pytest.mark.parametrize("path, kind", [("graphs/sim_closed_loop.yaml", "circle"), ("graphs/sim_closed_loop_100hz.yaml", "step"),
                                        ("graphs/sim_closed_loop_ff.yaml", "square")])
def test_a_compiled_closed_loop_gives_the_python_loops_run(path, kind):
    recs = []
    for compiled in (False, True):
        g = plateflow.load_graph(path, {"reference.kind": kind, "camera.dropout": 0.1}, compiled=compiled)
        ticks = round(4 * g.rate)
        rec = BallRun.find(g, ticks)
        run(g, ticks, SimClock(g.dt), observers=[rec.observer()])
        recs.append(rec)
    py, jit = recs
    assert py.n == jit.n > 100
    for name in ("X", "r", "q", "qdot", "tilt"):
        np.testing.assert_allclose(getattr(jit, name)[: jit.n], getattr(py, name)[: py.n], rtol=0, atol=1e-9)


def test_a_simulated_run_steps_over_idle_ticks_with_the_same_results():
    """The run loop steps over the ticks where no block runs and nothing is looked at; observers
    still see every multiple of their periods, a function registered at two periods is called
    once on a tick both fall on. Against the same graph ticked one tick at a time by hand."""
    g = plateflow.load_graph("graphs/sim_closed_loop.yaml")
    assert g.sched.period == 150 and g.sched.every["ball"] == 3 and g.sched.every["ctl.pid_x"] == 50
    calls = []
    X = g.reader("ball.X")
    both = lambda k: calls.append((k, *X()))  # noqa: E731
    res = run(g, 1000, SimClock(g.dt), observers=[(7, both), (50, both)])  # 7: not a divisor of the period
    by_hand = plateflow.load_graph("graphs/sim_closed_loop.yaml")
    X2, want = by_hand.reader("ball.X"), []
    for k in range(1000):
        by_hand.tick()
        if k % 7 == 0 or k % 50 == 0:
            want.append((k, *X2()))
    assert res.ticks == g.k == 1000
    a, b = np.array(calls), np.array(want)
    np.testing.assert_array_equal(a[:, 0], sorted(set(range(0, 1000, 7)) | set(range(0, 1000, 50))))
    np.testing.assert_array_equal(a, b)


def test_jit_auto_compiles_real_time_runs_and_long_simulated_runs_only():
    from plateflow.runners.cli.run import _compiled

    def args(**kw):
        return argparse.Namespace(**{"jit": "auto", "realtime": False, "duration": None, **kw})

    assert not _compiled(args())  # the default 10 s
    assert not _compiled(args(duration=COMPILE_FROM_S / 2))
    assert _compiled(args(duration=COMPILE_FROM_S))
    assert _compiled(args(realtime=True)) and _compiled(args(duration=1.0, realtime=True))  # deadlines gain from them
    assert not _compiled(args(jit="off", realtime=True))
    assert _compiled(args(jit="on")) and not _compiled(args(jit="off", duration=1e4))


def test_the_compiled_wrist_ik_solves_as_lapack_does_through_scipy():
    """Random Jacobians, singular ones (two equal columns) and non-finite inputs: the same
    minimum-norm steps, and zero steps where the Python block gives zero."""
    rng = np.random.default_rng(11)
    for locked in ([0, 1, 2], [0, 1]):
        py, jit = pair("wrist_ik", 1 / 30, locked=locked, rcond=1e-6)
        for i in range(300):
            J, d = rng.normal(size=(3, 6)), rng.normal(size=3) * 0.05
            if i % 7 == 0:
                J[:, 4] = J[:, 3]
            if i % 50 == 1:
                d[1] = np.nan
            if i % 50 == 2:
                J[2, 5] = np.inf
            a, b = py.output(d, J), jit.output(d, np.asfortranarray(J))
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
            assert np.isfinite(a).all() and (np.any(a) or i % 50 in (1, 2))


ODD = np.array([np.nan, np.inf, -np.inf, -0.0, 1e300, 5e-324])  # values a joint stage must pass as numpy does


def test_the_compiled_joint_stages_give_the_python_blocks_outputs():
    """The controller's small stages compiled (tracking error, wiring, residual, clip, low-pass,
    integrator) on random inputs with NaN, inf, -0.0 and extreme values mixed in: the Python
    block's outputs, bit for bit (a run compiled live replays in Python to the bit)."""
    rng = np.random.default_rng(5)
    dt = 1 / 30
    blocks = {name: pair(name, dt, **params) for name, params in (
        ("tracking_error", {}), ("wiring", {}), ("rotation_residual", {}), ("clip", {"n": 6, "limit": [0.05] * 3 + [0.1] * 3}),
        ("lowpass", {"n": 6, "tau": 0.02}), ("integrator", {}))}
    for b in blocks.values():
        for x in b:
            x.reset()
    for i in range(400):
        X, r, u6, q = rng.normal(0, 0.1, 4), rng.normal(0, 0.1, 4), rng.normal(0, 0.1, 6), rng.normal(0, 1, 6)
        R = pin.exp3(rng.normal(0, 0.5, 3))
        R_ref = pin.exp3(rng.normal(0, 0.5, 3))
        theta = rng.normal(0, 0.1, 3)
        u_x, u_y = rng.normal(0, 0.1, 2)
        if i % 5 == 0:  # an odd value in one place of each input
            for v in (X, r, u6, q, theta):
                v[rng.integers(v.size)] = rng.choice(ODD)
        calls = {"tracking_error": (X, r), "wiring": (u_x, u_y, R), "rotation_residual": (theta, R, R_ref),
                 "clip": (u6,), "lowpass": (u6,), "integrator": (q, u6)}
        for name, args in calls.items():
            py, jit = blocks[name]
            with np.errstate(all="ignore"):  # inf - inf in numpy's low-pass: NaN, as in the kernel
                a = py.output(*args)
            b = jit.output(*args)
            for x, y in zip(*((o,) if isinstance(o, np.ndarray) else o for o in (a, b))):
                assert x.shape == y.shape and y.dtype == np.float64
                np.testing.assert_array_equal(y, x)  # NaN where x has NaN
                np.testing.assert_array_equal(np.signbit(y), np.signbit(x))  # -0.0 where x has -0.0
        if i % 50 == 49:  # a NaN fed to the low-pass stays in its state, in both: start both again
            for x in blocks["lowpass"]:
                x.reset()
    # the clip by hand: limits 0.05 on the first three elements, 0.1 on the others
    clip = blocks["clip"][1]
    np.testing.assert_array_equal(clip.output(np.array([0.2, -0.2, 0.01, np.nan, np.inf, -np.inf])),
                                  [0.05, -0.05, 0.01, np.nan, 0.1, -0.1])


@pytest.mark.parametrize("name, params, args", [
    ("tracking_error", {}, (np.zeros(3), np.zeros(4))), ("wiring", {}, (0.0, 0.0, np.eye(2))),
    ("rotation_residual", {}, (np.zeros(3), np.eye(3), np.eye(4))), ("clip", {"n": 6}, (np.zeros(5),)),
    ("lowpass", {"n": 6, "tau": 0.02}, (np.zeros(7),)), ("integrator", {}, (np.zeros(6), np.zeros(5)))])
def test_a_compiled_joint_stage_refuses_an_input_of_the_wrong_size_as_numpy_does(name, params, args):
    """A compiled kernel reads what its loops index, unchecked: a wrong-sized input (a block
    elsewhere that breaks its port's shape) raises ValueError, as the Python block's numpy
    does, and never reads past an array."""
    for b in pair(name, 0.01, **params):
        b.reset()
        with pytest.raises(ValueError):
            b.output(*args)


def _gate_scenario(kind: str, rate: float, step_by_step: bool = False):
    """The safety gate, Python and compiled, on the same ticks of one scenario (nominal clock):
    their outputs per tick, and the two gates. step_by_step: the second gate is the compiled one
    that never takes its one-call balancing tick (as if q or the target were not finite every
    tick: the tick then runs its steps one by one, measurement, supervision, command)."""
    params = {"send_clock": "nominal", **({"hold": "level"} if kind == "stale" else {})}
    py, jit = pair("safety_gate", 1 / rate, **params)
    if step_by_step:
        py, jit = jit, pair("safety_gate", 1 / rate, **params)[1]
        jit._balance_tick = lambda *args: -1
    home, rng, out = np.array(py.q_home), np.random.default_rng(1), ([], [])
    n = int(4 * rate)
    for g in (py, jit):
        g.reset()
    for k in range(n):
        t = k / rate
        amp = {"jump": 0.6, "tilt": 0.5}.get(kind, 0.05)
        target = home + amp * np.sin(2.0 * t + np.arange(6)) * np.array([0.3, 0.3, 0.3, 1.0, 1.0, 0.5])
        if kind == "jump" and k % int(rate / 3) == 0:
            target = target + rng.normal(0.0, 0.3, 6)  # far past the step and speed bounds
        if kind == "nan" and 1.5 < t < 2.0:
            target = target * np.nan
        noise = rng.normal(0.0, 2e-4, 6)
        for g, o in zip((py, jit), out):
            q = g.last + noise
            if kind == "bias" and t > 1.5:
                q = q + np.array([0.0, 0.0, 0.0, 0.05 * (t - 1.5), 0.0, 0.0])
            if kind == "stall" and t > 1.5:
                q = g._frozen
            elif kind == "stall":
                g._frozen = q.copy()
            if kind == "deviation" and t > 2.0:
                q = q + np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
            if kind == "exit" and k == n // 2:
                g.finish()
            joint_age = 0.5 if kind == "stale" and 1.5 < t < 2.5 else 0.002
            cmd, send, mode, *_ = g.output(target, q, joint_age, 0.01, 7.0, 1.0, 1.0, 1.0)
            o.append(np.r_[cmd, send, mode])
    return np.array(out[0]), np.array(out[1]), py, jit


@pytest.mark.parametrize("rate", [30.0, 500.0])
@pytest.mark.parametrize("kind, shows", [
    ("run", None), ("jump", "step"), ("tilt", "tilt"), ("nan", "holding"), ("stale", "holding"), ("exit", "leaving"),
    ("bias", "fault: wrist_1 measured"), ("stall", "not following"), ("deviation", "from the last command")])
def test_the_compiled_safety_gate_sends_the_python_gates_commands_bit_for_bit(kind, shows, rate):
    a, b, py, jit = _gate_scenario(kind, rate)
    np.testing.assert_array_equal(a, b)
    assert py.message == jit.message and py.bounded == jit.bounded and py.mode_ == jit.mode_
    # each scenario reaches what it is about (else the two could agree on nothing happening)
    assert (a[:, 7] == 1.0).sum() > rate / 2  # balancing for more than half a second
    if shows in ("step", "tilt"):
        assert py.bounded[shows] > 0
    elif shows == "holding":
        assert (a[:, 7] == 2.0).any() and (a[-1, 7] == 1.0)
    elif shows == "leaving":
        assert a[-1, 7] == 4.0
    elif shows is not None:
        assert shows in py.message and py.mode_ == 5.0


@pytest.mark.parametrize("rate", [30.0, 500.0])
@pytest.mark.parametrize("kind", ["run", "jump", "tilt", "nan", "stale", "bias", "stall", "deviation"])
def test_the_one_call_balancing_tick_is_the_gates_tick_step_by_step(kind, rate):
    a, b, one, steps = _gate_scenario(kind, rate, step_by_step=True)
    np.testing.assert_array_equal(a, b)
    assert one.message == steps.message and one.bounded == steps.bounded and one.mode_ == steps.mode_
    np.testing.assert_array_equal(one._x_hist, steps._x_hist)
    np.testing.assert_array_equal(one._ends, steps._ends)
    assert (a[:, 7] == 1.0).sum() > rate / 2


@pytest.mark.parametrize("jit, says", [("on", True), ("off", False)])
def test_a_run_whose_kernels_took_long_to_compile_says_so_once_built(jit, says, monkeypatch, capsys):
    """numba compiling the kernels (8-10 s once after an install) is explained, not silent; a run
    without them never mentions it. The threshold is lowered so that loading from the cache counts."""
    from conftest import ROOT

    from plateflow.runners.cli import main, run

    monkeypatch.setattr(run, "SLOW_COMPILE_S", 0.0)
    assert main(["run", str(ROOT / "graphs" / "sim_closed_loop.yaml"), "--duration", "0.1", "--jit", jit]) == 0
    assert ("compiled the blocks' kernels in" in capsys.readouterr().err) == says


def test_only_cached_refuses_a_kernel_numba_would_compile_and_loads_one_it_compiled(tmp_path):
    """jit.only_cached(): in a process whose numba cache (NUMBA_CACHE_DIR, a new folder) lacks
    a kernel, entry() raises NotCompiled before compiling anything; once a process compiled it,
    the next one loads it under only_cached(); editing the kernel's file makes it stale again
    (numba's own rule: the file's time stamp and size). jit.announcing()'s callback is told of
    the compile, and not of the load."""
    import os
    import subprocess
    import sys

    (tmp_path / "kern.py").write_text("def twice(x):\n    return 2.0 * x\n")
    probe = ("import sys; sys.path.insert(0, {d!r}); import kern; from plateflow.blocks import jit\n"
             "with jit.announcing(lambda name: print('compiling', name)):\n"
             "    try:\n"
             "        with jit.only_cached():\n"
             "            f = jit.entry(kern.twice, jit.f(jit.f))\n"
             "        print('loaded')\n"
             "    except jit.NotCompiled as e:\n"
             "        print('not compiled', e)\n"
             "        f = jit.entry(kern.twice, jit.f(jit.f))\n"
             "print(f(1.5))\n").format(d=str(tmp_path))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        return subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=300).stdout

    assert run() == "not compiled kern.twice\ncompiling kern.twice\n3.0\n"  # announcing() told before it compiled
    assert run() == "loaded\n3.0\n"
    (tmp_path / "kern.py").write_text("def twice(x):\n    return 2.0 * x  # edited\n")
    assert run().startswith("not compiled")


GATE_THEN_LOWPASS = """
name: gate_then_lowpass
rate: 100
inputs:
  q_target: {shape: [6], unit: rad}
  q: {shape: [6], unit: rad}
  age: {shape: [], unit: s, default: 0}
  robot_mode: {shape: [], unit: "1", default: 7}
  safety_mode: {shape: [], unit: "1", default: 1}
  running: {shape: [], unit: "1", default: 1}
outputs:
  q_cmd: {shape: [6], unit: rad}
  smooth: {shape: [6], unit: rad}
blocks:
  gate: {type: safety_gate, send_clock: nominal, settle: 0, ramp: 0}
  lp: {type: lowpass, n: 6, tau: 0.05}
connections:
  - q_target -> gate.q_target
  - q -> gate.q
  - age -> gate.joint_age
  - age -> gate.ball_age
  - robot_mode -> gate.robot_mode
  - safety_mode -> gate.safety_mode
  - running -> gate.program_running
  - running -> gate.link
  - gate.q_cmd -> lp.u
  - gate.q_cmd -> q_cmd
  - lp.y -> smooth
"""


def test_a_run_that_starts_now_with_a_kernel_missing_runs_every_block_in_python(tmp_path, monkeypatch):
    """The gate's kernels in numba's cache but not the lowpass's (configured after it): the run
    starts now in Python, on a schedule loaded again, and gives what a graph built in Python from
    the start gives. Built on the blocks the compiled attempt had configured, the gate kept its
    compiled arithmetic beside its Python lists and raised at the first tick."""
    from plateflow.blocks import jit
    from plateflow.blocks.control import lowpass
    from plateflow.compile import load_scheduled
    from plateflow.graph import Graph
    from plateflow.runners.fixedrate import kernels_ahead

    path = tmp_path / "g.yaml"
    path.write_text(GATE_THEN_LOWPASS)
    entry = jit.entry

    def lowpass_not_cached(fn, signature, calls=()):
        if fn is lowpass._lowpass_kernel and jit._only_cached[0]:
            raise jit.NotCompiled(fn.__qualname__)
        return entry(fn, signature, calls)

    monkeypatch.setattr(jit, "entry", lowpass_not_cached)
    started = []
    monkeypatch.setattr(kernels_ahead.subprocess, "Popen", lambda cmd, **kw: started.append(cmd) or SimpleNamespace(pid=0))
    graph, child = kernels_ahead.start_now(load_scheduled(path), lambda: load_scheduled(path), str(path), [], None)
    assert child is not None and started[0][-2:] == [str(path), "--compile"]
    plain = Graph(load_scheduled(path), False)
    home = np.array(graph.sched.blocks[0].q_home)
    q = q_plain = home
    for k in range(60):
        target = home + 0.05 * np.sin(0.1 * k + np.arange(6))
        out, want = graph.step({"q_target": target, "q": q}), plain.step({"q_target": target, "q": q_plain})
        for name in ("q_cmd", "smooth"):
            np.testing.assert_array_equal(out[name], want[name])
        q, q_plain = out["q_cmd"], want["q_cmd"]
    assert np.abs(q - home).max() > 0.01  # the gate balanced and moved the arm
