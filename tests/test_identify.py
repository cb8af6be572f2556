"""plateflow identify: the shipped example recovers the values its recording was made with;
a recording that does not excite a parameter says so; bad identification files are one line."""

import math
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import ROOT

from plateflow.runners.cli import main
from plateflow.runners.identify.fit import fit
from plateflow.runners.identify.session import Session
from plateflow.runners.identify.spec import load_ident

EXAMPLE = ROOT / "graphs" / "examples" / "identify.yaml"
FRAME = 1 / 30
# the values graphs/examples/identify_session.mcap was recorded with (its recipe in docs/guides/identification.md)
TRUTH = {"camera.latency": 2 * FRAME, "ball.c": 2 / 3, "ball.damping": 0.05, "firmware.bandwidth": 40.0,
         "motion.plate_offset[2]": 0.08}


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The shipped example, named as a user names it from another folder (its shipped copy)."""
    import os

    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("elsewhere"))
    try:
        session = Session(load_ident("graphs/examples/identify.yaml"))
    finally:
        os.chdir(here)
    assert session.ident.path.resolve() == EXAMPLE.resolve()
    return session, fit(session)


def test_the_example_recovers_the_recorded_truths(example):
    """Latency exactly in frames, c within 5 %, damping within 0.01 1/s, servo bandwidth within
    5 %, the plate's offset within 2 mm, each inside its 95 % interval."""
    _, f = example
    got = {e.parameter.name: e for e in f.estimates}
    assert abs(got["camera.latency"].value - TRUTH["camera.latency"]) < 1e-9 and got["camera.latency"].identified
    assert abs(got["ball.c"].value / TRUTH["ball.c"] - 1) < 0.05
    assert abs(got["ball.damping"].value - TRUTH["ball.damping"]) < 0.01
    assert abs(got["firmware.bandwidth"].value / TRUTH["firmware.bandwidth"] - 1) < 0.05
    assert abs(got["motion.plate_offset[2]"].value - TRUTH["motion.plate_offset[2]"]) < 0.002
    for name in ("ball.c", "ball.damping", "firmware.bandwidth", "motion.plate_offset[2]"):
        assert abs(got[name].value - TRUTH[name]) <= got[name].half_width + 1e-9, name
    assert all(got[n].identified for n in TRUTH)
    # the residual of the camera is its noise (1 mm), of the simulated joints nothing
    assert 0.0009 < f.rms["meas"] < 0.0011 and f.rms["q"] < 1e-9


def test_the_overrides_file_holds_the_estimates(example):
    session, f = example
    out = f.overrides(session)
    assert out["ball.inertia"] == "custom" and abs(out["ball.c"] - 2 / 3) < 0.05 * 2 / 3
    assert out["motion.centre"] == "carried"  # the model the offset was identified with
    assert out["motion.plate_offset"][:2] == [0.0, 0.0] and abs(out["motion.plate_offset"][2] - 0.08) < 0.002


@pytest.fixture(scope="module")
def fixed_centre(tmp_path_factory):
    """The example's first 6 s fitted for c and the plate offset with the model's plate centre
    fixed (the pipeline's plant) and the latency and servos at their truths."""
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc.update(recording=str(EXAMPLE.parent / "identify_session.mcap"), model=str(ROOT / "graphs" / "identify_rig.yaml"),
               windows=[[0, 6]])
    doc["set"] = {**doc["set"], "motion.centre": "fixed", "camera.latency": 2 * FRAME, "firmware.bandwidth": 40.0}
    doc["with"] = {"ball.inertia": "custom"}
    doc["parameters"] = {k: v for k, v in doc["parameters"].items() if k in ("ball.c", "motion.plate_offset[2]")}
    path = tmp_path_factory.mktemp("fixed") / "fixed.yaml"
    path.write_text(yaml.safe_dump(doc))
    session = Session(load_ident(path))
    return session, fit(session)


def test_a_parameter_the_model_does_not_feel_is_not_identified_and_left_at_its_start(fixed_centre):
    """With the plate centre fixed, the plate's offset moves neither the ball (it feels only the
    plate's rotation) nor the joints: no information, an unbounded interval, and the overrides
    file keeps the start (0.05) where the truth was 0.08."""
    session, f = fixed_centre
    offset = next(e for e in f.estimates if e.parameter.name == "motion.plate_offset[2]")
    assert not offset.identified and math.isinf(offset.half_width) and "does not excite it" in offset.reason
    assert f.overrides(session)["motion.plate_offset"] == [0.0, 0.0, 0.05]


def test_a_recording_that_does_not_excite_the_ball_says_so(tmp_path):
    """A 4 s hold: the ball stays at the centre, so its inertia and damping are not identified
    from it (their intervals are wider than their bounds), the servo bandwidth still is."""
    rec = tmp_path / "hold.mcap"
    assert main(["run", str(ROOT / "graphs" / "sim_closed_loop.yaml"), "--duration", "4", "--set", "reference.kind=hold",
                 "--set", "firmware.bandwidth=40", "--signals", "q_cmd=ctl.q_target,q=firmware.q,meas=camera.meas",
                 "--log", str(rec)]) == 0
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc.update(recording=str(rec), model=str(ROOT / "graphs" / "identify_rig.yaml"), windows=[[0, 4]])
    doc["parameters"] = {k: v for k, v in doc["parameters"].items() if k in ("ball.damping", "firmware.bandwidth")}
    path = tmp_path / "hold.yaml"
    path.write_text(yaml.safe_dump(doc))
    f = fit(Session(load_ident(path)))
    got = {e.parameter.name: e for e in f.estimates}
    assert not got["ball.damping"].identified and "does not excite it" in got["ball.damping"].reason
    assert got["firmware.bandwidth"].identified and abs(got["firmware.bandwidth"].value - 40) < 0.4


def test_the_table_says_what_was_not_identified_and_why(example, fixed_centre):
    from plateflow.runners.cli.identify import table

    text = table(fixed_centre[1])
    assert "not identified from this recording" in text and "correlation of the fitted parameters" in text
    assert "residual RMS per signal" in text
    assert "whole steps of 0.03333" in table(example[1])


@pytest.mark.parametrize("edit, message", [
    ({"bogus": 1}, "bogus: unknown key"),
    ({"parameters": {"ball.c": {"start": 2.0, "bounds": [0.05, 1.5]}}}, "parameters.ball.c: expected LO < HI and the start"),
    ({"parameters": {"ball.nope": {"start": 1.0, "bounds": [0, 2]}}}, "parameters.ball.nope: no parameter ball.nope"),
    ({"parameters": {"ball.c[1]": {"start": 0.4, "bounds": [0, 2]}}}, "ball.c is a number: no [i]"),
    ({"compare": {"X": {"topic": "/meas"}}}, "compare.X: not an output of identify_rig"),
    ({"inputs": {"q_cmd": "joint states"}}, "inputs.q_cmd: expected a ROS topic"),
    ({"recording": "nowhere.mcap"}, "recording: no such file or folder"),
    ({"compare": {"meas": {"topic": "/nope", "weight": 1}}}, "no topic /nope in the recording"),
    ({"windows_from": "first"}, "windows_from: expected recording"),
    ({"screen": -1}, "screen: expected a whole number from 0"),
])
def test_bad_identification_files_are_one_located_line(tmp_path, capsys, edit, message):
    text = EXAMPLE.read_text()
    doc = yaml.safe_load(text)
    doc.update(recording=str(ROOT / "graphs" / "examples" / "identify_session.mcap"),
               model=str(ROOT / "graphs" / "identify_rig.yaml"))
    doc.update(edit)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    assert main(["identify", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and f"{path}:" in err and "Traceback" not in err, err


def test_identify_runs_from_another_folder_and_its_overrides_load_in_the_closed_loop(tmp_path, example):
    session, f = example
    out = tmp_path / "rig.yaml"
    out.write_text(yaml.safe_dump(f.overrides(session)))
    r = subprocess.run([sys.executable, "-m", "plateflow", "run", "graphs/sim_closed_loop.yaml", "--set-file", str(out),
                        "--duration", "2"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "ball on the plate              yes" in r.stdout, r.stderr


def test_the_excitation_session_stays_inside_the_gate_s_bounds():
    """graphs/identify_excitation.yaml's chirp, run on the simulator's closed loop: the plate
    tilts less than the gate's max_tilt and no joint moves faster than its max_speed, with a
    margin, and the ball stays on."""
    import plateflow
    from plateflow.runners.ballplate.scenario import simulate

    robot = plateflow.load_graph(ROOT / "graphs" / "identify_excitation.yaml")
    sets = {k: v for k, v in robot.params.items() if k.startswith("robot.reference.")}
    assert sets["robot.reference.kind"] == "chirp"
    _, rec, _ = simulate(ROOT / "graphs" / "sim_closed_loop.yaml", 25.0,
                         {k.replace("robot.", "", 1): v for k, v in sets.items()})
    s = rec.scores()
    assert s["on_plate"] and s["max_tilt_rad"] < 0.8 * robot.params["robot.gate.max_tilt"]
    assert s["max_joint_speed_rad_s"] < 0.85 * robot.params["robot.gate.max_speed"]


def test_the_shipped_recording_is_what_its_recipe_makes(tmp_path):
    """graphs/examples/identify_session.mcap against the docs' command that makes it, run again
    into another file: the same rows, bit for bit (a change to the simulator that moves the
    recording fails here until the example is recorded again with that command)."""
    import numpy as np
    from conftest import doc_text

    from plateflow.runners.recordings.readback import read_log

    line = next(x.strip() for x in doc_text().splitlines() if "--log graphs/examples/identify_session.mcap" in x)
    words = line.split()
    again = tmp_path / "again.mcap"
    assert main(words[1:-1] + [str(again)]) == 0
    a, b = read_log(ROOT / "graphs" / "examples" / "identify_session.mcap"), read_log(again)
    np.testing.assert_array_equal(a.t, b.t)
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)


@pytest.mark.parametrize("args, message", [
    (["--recording", "nosuch.mcap"], "--recording: no such file or folder: nosuch.mcap"),
    (["--window", "5,1"], "--window: expected 0 <= FROM < TO, got 5,1"),
    (["--window", "five"], "--window: expected FROM,TO in s, got five"),
])
def test_bad_recording_and_window_options_are_one_line(args, message, capsys):
    assert main(["identify", "graphs/examples/identify.yaml", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_camera_s_held_frames_are_left_out_of_the_cost(monkeypatch):
    """A tracker that drops a frame sends the last one again: a sample equal to the one before is
    no measurement. Every fifth camera sample of the shipped recording made a copy of the one
    before it: exactly those ticks leave the compared camera samples (the recording has one of its
    own: the camera's first frames, before its latency has passed, repeat its initial value), the
    joints keep all theirs, and the session counts them."""
    from plateflow.runners.identify.session import Session
    from plateflow.runners.recordings import bagreplay

    clean = Session(load_ident(EXAMPLE))
    real = bagreplay.read_recording
    injected = set()

    def held_every_fifth(*a, **k):
        replay = real(*a, **k)
        seq, rec = replay.values["_seq_meas"], replay.values["_rec_meas"]
        ticks = np.flatnonzero(np.diff(np.concatenate([[0.0], seq])) > 0)
        for i in range(5, ticks.size, 5):  # the value held from the sample before, up to the next sample
            end = ticks[i + 1] if i + 1 < ticks.size else rec.shape[0]
            rec[ticks[i]:end] = rec[ticks[i - 1]]
            injected.add(int(ticks[i]))
        return replay

    monkeypatch.setattr(bagreplay, "read_recording", held_every_fifth)
    held = Session(load_ident(EXAMPLE))
    (c0, _, t_clean, _), (c1, _, t_held, _) = clean.compared[0], held.compared[0]
    assert c0.output == c1.output == "meas" and clean.held["meas"] == 1
    left = [t for t in t_clean if int(t) not in injected]
    np.testing.assert_array_equal(t_held, left)
    assert held.held["meas"] == 1 + (t_clean.size - len(left))
    assert held.compared[1][2].size == clean.compared[1][2].size  # the joints: all theirs


@pytest.mark.parametrize("damage, said", [
    ("flip", "cannot be read (ReaderError: Chunk checksum mismatch.): a corrupt or truncated recording"),
    ("cut", "identify.yaml:20: windows[0] [0, 20]: ends past the end of cut.mcap, which holds 3.06 s"),
    ("--window 30,40", "--window 30,40: starts past the end of identify_session.mcap, which holds 20.00 s"),
    ("--window 10,25", "--window 10,25: ends past the end of identify_session.mcap"),
])
def test_a_damaged_recording_or_a_window_past_its_end_is_one_line_and_exit_2(tmp_path, capsys, damage, said):
    """Bytes flipped inside a chunk, a file cut at 200 kB, a window after the end or running past
    it: one line naming the file (or the --window, or the file's windows line) and what it holds,
    exit 2, no fit; never a traceback, never a fit of less than was asked."""
    data = bytearray((EXAMPLE.parent / "identify_session.mcap").read_bytes())
    argv = ["identify", str(EXAMPLE)]
    if damage == "flip":
        for i in range(len(data) // 2, len(data) // 2 + 64):
            data[i] ^= 0xFF
        (tmp_path / "flip.mcap").write_bytes(data)
        argv += ["--recording", str(tmp_path / "flip.mcap")]
    elif damage == "cut":
        (tmp_path / "cut.mcap").write_bytes(data[:200_000])
        argv += ["--recording", str(tmp_path / "cut.mcap")]
    else:
        argv += damage.split()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert said in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def test_a_fit_left_far_above_the_stated_noise_says_it_did_not_converge_and_writes_nothing(tmp_path, capsys):
    """The example's first 2 s with every parameter at its truth but the damping, whose bounds
    [0.5, 1] leave out its truth (0.05): the estimate sits at the bound (reported so, not as
    identified) and the camera's residual stays far above its stated 1 mm, so identify says the fit
    did not converge, exits 1 and writes no overrides file."""
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc.update(recording=str(EXAMPLE.parent / "identify_session.mcap"), model=str(ROOT / "graphs" / "identify_rig.yaml"),
               windows=[[0, 2]], starts=1)
    doc["set"] = {**doc["set"], "camera.latency": TRUTH["camera.latency"], "ball.c": TRUTH["ball.c"],
                  "firmware.bandwidth": TRUTH["firmware.bandwidth"], "motion.plate_offset": [0, 0, 0.08]}
    doc["parameters"] = {"ball.damping": {"start": 0.8, "bounds": [0.5, 1.0]}}
    path = tmp_path / "wrong_bounds.yaml"
    path.write_text(yaml.safe_dump(doc))
    out = tmp_path / "o.yaml"
    assert main(["identify", str(path), "--out", str(out)]) == 1
    said = capsys.readouterr()
    assert "the fit did not converge: meas's residual RMS" in said.err and "over 2 x its stated noise 0.001" in said.err
    assert "at its bound (0.5)" in said.out and not out.exists()


def _whole(session, values):
    """The compared signals of a plain run of the whole model (load_graph, every block computed
    a tick at a time by the scheduler) on the session's recorded inputs."""
    from plateflow.graph import load_graph
    from plateflow.runners.fixedrate.clock import SimClock
    from plateflow.runners.fixedrate.run import run
    from plateflow.runners.recordings.csvfile import Replay

    g = load_graph(session.ident.model, session.overrides(values), compiled=True)
    got = {c.output: [] for c, *_ in session.compared}
    readers = {name: g.reader(name) for name in got}
    every = {c.output: e for c, e, *_ in session.compared}
    observers = [(every[name], lambda k, name=name: got[name].append(np.array(readers[name](), float).ravel()))
                 for name in got]
    run(g, session.n, SimClock(g.dt), Replay(np.arange(session.n) * g.dt, session.inputs, [], 0), observers,
        finish_limit=0.0)
    return {c.output: np.array(got[c.output])[ticks // e] for c, e, ticks, _ in session.compared}


def test_an_evaluation_computes_only_what_its_change_reaches_and_equals_the_whole_model(example):
    """After a first evaluation, changing c runs the ball and the camera only, the latency the
    camera only, the servos all four; each evaluation (a block at a time, the ball's and the
    servos' own compiled loops over their firings) gives compared signals equal, bit for bit,
    to a plain run of the whole model on the same inputs; one over the first 4000 ticks gives
    that run's samples before them."""
    from plateflow.runners.identify.reuse import Cones

    shipped, _ = example
    session = Session(shipped.ident)
    start = {p.name: p.start for p in session.ident.parameters}
    assert isinstance(session.cones, Cones) and session.cones.blockwise
    runs = []
    for change in ({}, {"ball.c": 0.55}, {"camera.latency": 3 * FRAME}, {"ball.damping": 0.08},
                   {"motion.plate_offset[2]": 0.07}, {"firmware.bandwidth": 45.0}):
        values = {**start, **change}
        before = dict(session.cones.ran)
        got = session.simulate(values)
        runs.append({b for b in before if session.cones.ran[b] > before[b]})
        ref = _whole(session, values)
        if change == {"ball.c": 0.55}:
            ref_c = ref
        for name in ref:
            np.testing.assert_array_equal(got[name], ref[name], err_msg=f"{change}: {name}")
    assert runs == [{"firmware", "motion", "ball", "camera"}, {"ball", "camera"}, {"camera"}, {"ball", "camera"},
                    {"motion", "ball", "camera"}, {"firmware", "motion", "ball", "camera"}]
    # the joints alone: the servos' block alone, and none at all once it is cached
    before = dict(session.cones.ran)
    session.simulate({**start, "firmware.bandwidth": 50.0}, {"q"})
    session.simulate({**start, "firmware.bandwidth": 50.0}, {"q"})
    assert {b: session.cones.ran[b] - before[b] for b in before} == {"firmware": 1, "motion": 0, "ball": 0, "camera": 0}
    # a horizon (the grown fit's): every block run again over that many ticks alone (a kept run of
    # the whole session is no run of the first 4000 ticks), its samples the whole run's first ones
    before = dict(session.cones.ran)
    short = session.simulate({**start, "ball.c": 0.55}, until=4000)
    assert all(session.cones.ran[b] == before[b] + 1 for b in before)
    for c, _, ticks, _ in session.compared:
        assert len(short[c.output]) == (ticks < 4000).sum() > 0
        np.testing.assert_array_equal(short[c.output], ref_c[c.output][:len(short[c.output])])


def test_recorded_inputs_that_are_not_finite_are_held_as_the_live_graph_holds_them(example):
    """A recording whose joint targets hold a NaN row and an inf, and whose time_from_start is NaN
    for its first 0.2 s, then each target's 1/30 s, 20 ms for a while, 0 and inf once each: the
    model a block at a time (the servos' compiled loop taking each segment's time from it) equals,
    bit for bit, the whole model on the scheduler, whose input setters reject and hold."""
    from plateflow.runners.identify.reuse import held_inputs

    shipped, _ = example
    session = Session(shipped.ident)
    q = session.inputs["q_cmd"].copy()
    q[3000] = np.nan
    q[4500, 2] = np.inf
    tfs = np.full(session.n, FRAME)
    tfs[:300], tfs[6000:7500], tfs[8000], tfs[9000] = np.nan, 0.02, 0.0, np.inf
    session.inputs = {"q_cmd": q, "tfs": tfs}  # what a recording of /time_from_start would give
    session.held_inputs = {"q_cmd": held_inputs(q, np.array(session.base.input_specs["q_cmd"].default)),
                           "tfs": held_inputs(tfs, 0.0)}
    assert session.held_inputs["tfs"][:300] == [0.0] * 300 and session.held_inputs["tfs"][9000] == FRAME  # held, as rejected
    np.testing.assert_array_equal(session.held_inputs["q_cmd"][3000], q[2999])
    values = {p.name: p.start for p in session.ident.parameters}
    got, ref = session.simulate(values), _whole(session, values)
    for name in ref:
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)
    assert not np.array_equal(got["q"], shipped.simulate(values)["q"])  # the segments' times were felt


def test_a_model_with_a_loop_is_simulated_whole_and_equals_the_scheduler(tmp_path, example):
    """A model with a loop beside its chain (the camera's positions summed with their own echo
    through a one-tick delay): no block order runs each after all it reads, so each evaluation
    runs the whole model on the scheduler, and equals a plain run of it."""
    doc = yaml.safe_load((ROOT / "graphs" / "identify_rig.yaml").read_text())
    doc["blocks"]["echo"] = {"type": "sum", "shape": [2], "kb": 0.5, "rate": 30}
    doc["blocks"]["hold"] = {"type": "delay", "shape": [2], "ticks": 1, "rate": 30}
    doc["connections"] += ["camera.meas -> echo.a", "hold.y -> echo.b", "echo.y -> hold.u"]
    (tmp_path / "loop_rig.yaml").write_text(yaml.safe_dump(doc))
    ident = yaml.safe_load(EXAMPLE.read_text())
    ident.update(model=str(tmp_path / "loop_rig.yaml"), recording=str(EXAMPLE.parent / ident["recording"]))
    (tmp_path / "loop.yaml").write_text(yaml.safe_dump(ident))
    session = Session(load_ident(tmp_path / "loop.yaml"))
    assert not session.cones.blockwise
    values = {p.name: p.start for p in session.ident.parameters} | {"ball.c": 0.55}
    got, ref = session.simulate(values), _whole(session, values)
    for name in ref:
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)


def test_a_model_block_that_raises_mid_session_is_one_line_naming_it(tmp_path, capsys):
    """A model whose camera feeds a block of the user's own that raises once the ball is 1 cm
    out: `identify` stops with one line naming the block, its type and the tick, exit 1, and
    writes no overrides file."""
    (tmp_path / "tripwire.py").write_text(
        "import plateflow\n\n\n@plateflow.register('tripwire_41')\nclass Tripwire(plateflow.Block):\n"
        "    inputs = (plateflow.Port('u', (2,), 'm'),)\n    outputs = (plateflow.Port('y', (2,), 'm'),)\n"
        "    pure = True\n\n    def output(self, u):\n        if abs(u[0]) > 0.01:\n"
        "            raise ValueError('the ball left the centre')\n        return u\n")
    doc = yaml.safe_load((ROOT / "graphs" / "identify_rig.yaml").read_text())
    doc["imports"] = [str(tmp_path / "tripwire.py")]
    doc["blocks"]["trip"] = {"type": "tripwire_41", "rate": 30}
    doc["connections"] = [c if c != "camera.meas -> meas" else "trip.y -> meas" for c in doc["connections"]]
    doc["connections"].append("camera.meas -> trip.u")
    (tmp_path / "trip_rig.yaml").write_text(yaml.safe_dump(doc))
    ident = yaml.safe_load(EXAMPLE.read_text())
    ident.update(model=str(tmp_path / "trip_rig.yaml"), recording=str(EXAMPLE.parent / ident["recording"]))
    (tmp_path / "trip.yaml").write_text(yaml.safe_dump(ident))
    out = tmp_path / "o.yaml"
    assert main(["identify", str(tmp_path / "trip.yaml"), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    said = re.fullmatch(r"error: block trip \(tripwire_41\) raised ValueError: the ball left the centre at tick (\d+) "
                        r"\(t = (\S+) s\)", err[-1])
    assert said, err[-1]
    # the first tick of the camera's period at which the model's ball (from the file's starts) is 1 cm out
    session = Session(load_ident(tmp_path / "trip.yaml"))
    values = {p.name: p.start for p in session.ident.parameters}
    g = __import__("plateflow").load_graph(EXAMPLE.parent.parent / "identify_rig.yaml", session.overrides(values))
    k, every = 0, g.sched.every["camera"]
    read = g.reader("camera.meas")
    feed = session.held_inputs["q_cmd"]
    while True:
        g.step({"q_cmd": feed[k]})
        if k % every == 0 and abs(read()[0]) > 0.01:
            break
        k += 1
    assert int(said.group(1)) == k and float(said.group(2)) == pytest.approx(k / 1500, abs=1e-6)
    assert not out.exists()


@pytest.mark.parametrize("seed, dropout", [(11, 0.2), (22, 0.0)])
def test_a_truth_drawn_at_random_is_found_from_the_model_s_defaults_or_the_fit_says_it_did_not_converge(
        tmp_path, seed, dropout):
    """Issue 41's acceptance on a fixed seed list (bench/identify_truths.py draws more): a truth in
    its ranges (latency 1-5 frames, c 0.3-1.0, damping 0-0.2 1/s, servos 15-150 rad/s, offset
    0.03-0.15 m), a 20 s session recorded as the guide says (with 20 % of the camera's frames
    dropped, or none), identified with the shipped file from its starts: the latency exact, c
    within 5 %, the damping within 0.01 1/s, the servos within 10 %, the offset within 2 mm; or
    the fit says it did not converge. Seed 11's truth is 1 frame late, which costs exactly what 0
    frames do (the camera rounds a latency up to a frame): the fit says 1 frame, the one of the two
    nearest its start. Seed 22's (4 frames late, damping 0.018 1/s) stopped 5 frames late with a
    damping of 0.34 1/s, far above the camera's noise, until the fit from the starts over a grown
    horizon: it is found, and each interval covers its truth."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("identify_truths", ROOT / "bench" / "identify_truths.py")
    truths = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(truths)
    truth, verdict, f = truths.case(seed, dropout, tmp_path)
    said = f"truth {truth}; estimates " + "; ".join(f"{e.parameter.name} {e.value:.6g} +- {e.half_width:.3g}"
                                                    for e in f.estimates) + f"; rms {f.rms}; failed {f.failed}"
    assert verdict["passed"] and verdict["converged"] and verdict["within"], said
    latency = next(e for e in f.estimates if e.parameter.name == "camera.latency")
    assert latency.identified, said  # 0 and 1 frame are one camera, not a neighbour that fits as well
    if seed == 11:
        assert abs(truth["camera.latency"] - FRAME) < 1e-9 and latency.profile[0.0] == latency.profile[latency.value], said
    else:
        assert all(verdict["covered"].values()), said


class _LinearSession:
    """y = a f1 + b f2 + noise at 400 samples: a least-squares problem whose estimate, covariance
    sigma^2 (X^T X)^-1 and correlation are known by hand. The interface fit() uses of a Session."""

    def __init__(self, X, y):
        from types import SimpleNamespace

        from plateflow.runners.identify.spec import Compare, Parameter

        self.X, self.dt, self.evaluations = X, 0.01, 0
        self.ident = SimpleNamespace(parameters=[Parameter(n, n, None, 0.5, -5.0, 5.0, None) for n in "ab"],
                                     starts=1, seed=0, screen=0)
        self.compared = [(Compare("y", "/y", 1.0, 0.01), 1, np.arange(len(y)), y.reshape(-1, 1))]

    def simulate(self, values, only=None, until=None):
        self.evaluations += 1
        return {"y": (self.X[:until] @ np.array([values["a"], values["b"]])).reshape(-1, 1)}

    def residuals(self, values, only=None, scale=None, until=None):
        got = self.simulate(values, only, until)["y"]
        return ((got - self.compared[0][3][:len(got)]) / (scale or {}).get("y", 1.0)).ravel()

    def errors(self, values):
        return {"y": self.residuals(values)}


@pytest.mark.parametrize("eps, identified", [(0.2, True), (0.05, False)])
def test_intervals_and_correlation_are_the_least_squares_ones_and_a_pair_beyond_0_99_is_not_identified(eps, identified):
    """f1 = t, f2 = t + eps sin(7 t): with eps 0.2 the estimates correlate at -0.972, each
    identified, its estimate the ordinary least-squares one and its 95 % interval 1.96 sqrt(s^2
    (X^T X)^-1) with s^2 = RSS / m (the fit's per-signal noise); with eps 0.05 beyond -0.99,
    both said not identified, for the correlation (-0.998). (0.95, the limit before, called the
    first not identified.)"""
    from plateflow.runners.identify.fit import fit

    t = np.linspace(0.0, 1.0, 400)
    X = np.column_stack([t, t + eps * np.sin(7 * t)])
    y = X @ [1.2, -0.7] + np.random.default_rng(5).normal(0.0, 0.01, t.size)
    beta, rss, *_ = np.linalg.lstsq(X, y, rcond=None)
    cov = rss[0] / t.size * np.linalg.inv(X.T @ X)
    rho = cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])
    assert (abs(rho) < 0.99) == identified and abs(rho) > 0.95
    f = fit(_LinearSession(X, y))
    for i, e in enumerate(f.estimates):
        assert e.value == pytest.approx(beta[i], rel=1e-6, abs=1e-9)
        assert e.half_width == pytest.approx(1.959963984540054 * np.sqrt(cov[i, i]), rel=1e-4)
        assert e.identified == identified, e.reason
        assert identified or e.reason.startswith(f"correlated {rho:+.3f} with ")
    assert f.correlation[0, 1] == pytest.approx(rho, abs=1e-4)
