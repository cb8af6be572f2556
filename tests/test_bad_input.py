"""A corpus of bad graph files, command lines and replay files, run through the CLI as a user
would: each one exits 2 (never 0, never a traceback), names the file and line or the option, says
what is wrong in words a user can act on, and is refused fast and small (time and peak memory
bounded). One row a case; CASES lists them by class.
"""

import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from conftest import ROOT

CTL = str(ROOT / "graphs" / "ball_on_plate_pid.yaml")
SIM = str(ROOT / "graphs" / "sim_closed_loop.yaml")
TIME_LIMIT = 60.0  # s for a whole process: a hang, not a speed (a rejection is well under a second; the imports and a
# sweep case took 26 s on a slow 2-core host beside the other test worker)
MEMORY_LIMIT_MB = 600  # peak resident memory of the process
SMALL = """\
name: small
rate: 100
inputs:  {u: {shape: [2], unit: rad}}
outputs: {y: {shape: [2], unit: rad}}
blocks:
  lp: {type: lowpass, n: 2, tau: 0.1}
connections: [u -> lp.u, lp.y -> y]
"""
SUB = """\
name: sub
rate: 50
inputs:  {a: {shape: [], unit: m}}
outputs: {b: {shape: [], unit: m}}
blocks:
  k: {type: gain, k: 2.0}
connections: [a -> k.u, k.y -> b]
"""


@dataclass
class Case:
    name: str
    kind: str  # the class of the issue it covers
    argv: list  # {d} is the case's folder
    words: list  # what the output (stderr and stdout) must contain
    files: dict = field(default_factory=dict)  # name -> text or bytes
    status: int = 2
    absent: list = field(default_factory=list)  # what the output must not contain


def top(include_line: str) -> str:
    return ("name: top\nrate: 100\ninputs: {a: {unit: m}}\noutputs: {b: {unit: m}}\nblocks:\n"
            f"  s: {include_line}\nconnections: [a -> s.a, s.b -> b]\n")


CASES = [
    # --- tracebacks before -------------------------------------------------------------------
    Case("include without a rate", "traceback", ["check", "{d}/g.yaml"],
         ["{d}/sub.yaml:1: rate: expected the base rate in Hz"],
         {"g.yaml": top("{include: sub.yaml}"), "sub.yaml": SUB.replace("rate: 50\n", "")}),
    *[Case(f"include rate {r}", "traceback", ["check", "{d}/g.yaml"],
           ["{d}/g.yaml:6: s: rate: expected a rate in Hz"],
           {"g.yaml": top(f"{{include: sub.yaml, rate: {r}}}"), "sub.yaml": SUB})
      for r in ("fast", "0", "-10", ".nan")],
    *[Case(f"graph rate {r}", "traceback", ["check", "{d}/g.yaml"], ["{d}/g.yaml:2: rate: expected the base rate in Hz"],
           {"g.yaml": SMALL.replace("rate: 100", f"rate: {r}")}) for r in (".inf", "1e-300", ".nan", "1e12")],
    Case("camera latency 1e12 s", "traceback", ["check", SIM, "--set", "camera.latency=1e12"],
         ["--set camera.latency=1e12: camera.latency: bad parameter: expected <= 10.0"]),
    Case("ball integration step 1e-300", "traceback", ["check", SIM, "--set", "ball.step=1e-300"],
         ["--set ball.step=1e-300: ball.step: bad parameter: expected >= 1e-06"]),
    Case("graph file not UTF-8", "traceback", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:3: not UTF-8 text (byte 0xff at line 3, column 7)"],
         {"g.yaml": SMALL.encode().replace(b"inputs:  {u:", b"inputs\xff {u:")}),
    Case("YAML nested 5000 deep", "traceback", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:2: YAML nested deeper than 64 levels"],
         {"g.yaml": "rate: 10\nblocks: " + "[" * 5000 + "]" * 5000 + "\n"}),
    Case("include chain 300 deep", "traceback", ["check", "{d}/g0.yaml"],
         ["include: includes nested deeper than 16 files"],
         {f"g{i}.yaml": top(f"{{include: g{i + 1}.yaml}}") for i in range(300)} | {"g300.yaml": SUB}),
    *[Case(f"--rate {v}", "traceback", ["run", CTL, "--rate", v], [f"--rate {v}: expected a positive, finite rate"])
      for v in ("inf", "nan", "0")],
    *[Case(f"--duration {v}", "traceback", ["run", CTL, "--duration", v],
           [f"--duration {v}: expected a positive, finite number of seconds"]) for v in ("inf", "nan", "-1", "0")],
    Case("--plot into a missing folder", "traceback", ["run", SIM, "--plot", "{d}/no/such/dir/p.png"],
         ["--plot {d}/no/such/dir/p.png: cannot write there (No such file or directory"]),
    Case("--log into a missing folder", "traceback", ["run", CTL, "--log", "{d}/no/such/dir/out.csv"],
         ["--log {d}/no/such/dir/out.csv: cannot write there (No such file or directory"]),
    Case("shared parameter of the wrong type from --set", "traceback", ["run", CTL, "--set", "kp=fast"],
         ["--set kp=fast: pid_x.kp: bad parameter: expected a number, got 'fast'"]),
    Case("--set without =", "traceback", ["run", CTL, "--set", "kp"], ["--set 'kp': expected NAME=VALUE"]),
    # --- accepted before, wrongly ------------------------------------------------------------
    Case("rate .nan on check", "accepted", ["check", "{d}/g.yaml"], ["rate: expected the base rate in Hz"],
         {"g.yaml": SMALL.replace("rate: 100", "rate: .nan")}),
    Case("input default of the wrong length", "accepted", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:3: u: default: expected 2 numbers (shape [2])"],
         {"g.yaml": SMALL.replace("unit: rad}}\nout", "unit: rad, default: [1, 2, 3]}}\nout")}),
    Case("input default of strings", "accepted", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:3: u: default: expected 2 numbers (shape [2])"],
         {"g.yaml": SMALL.replace("unit: rad}}\nout", "unit: rad, default: [a, b]}}\nout")}),
    Case("sum of m and m/s", "accepted", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:6: s.b: unit mismatch: v is m/s, expected m (the unit of s.a)"],
         {"g.yaml": "rate: 10\ninputs: {p: {unit: m}, v: {unit: m/s}}\noutputs: {y: {unit: m}}\nblocks:\n"
                    "  s: {type: sum}\nconnections: [p -> s.a, v -> s.b, s.y -> y]\n"}),
    Case("units on a subsystem's port", "accepted", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:7: s.a: unit mismatch: a is rad, the subsystem's input s.a is m"],
         {"g.yaml": top("{include: sub.yaml, rate: 50}").replace("inputs: {a: {unit: m}}", "inputs: {a: {unit: rad}}"),
          "sub.yaml": SUB}),
    Case("mixed units per element", "accepted", ["check", "{d}/g.yaml"],
         ["error.X: unit mismatch: X is [m, rad, rad, rad], expected [m, m, m/s, m/s]"],
         {"g.yaml": "rate: 30\ninputs: {X: {shape: [4], unit: [m, rad, rad, rad]}, r: {shape: [4], unit: [m, m, m/s, m/s]}}\n"
                    "outputs: {e: {shape: [2], unit: m}}\nblocks:\n  error: {type: tracking_error}\n"
                    "connections: [X -> error.X, r -> error.r, error.e_p -> e]\n"}),
    Case("blocks nosuch", "accepted", ["blocks", "nosuch"], ["blocks nosuch: no such block type"]),
    Case("sweep above Nyquist", "accepted", ["sweep", SIM, "--inject", "ctl.pid_x.u", "--freqs", "0.5,18"],
         ["--freqs 18: above the Nyquist frequency 15 Hz of ctl.pid_x.u (sampled at 30 Hz)"]),
    Case("--set-file that does not exist", "traceback", ["run", CTL, "--set-file", "{d}/nope.yaml"],
         ["plateflow: --set-file {d}/nope.yaml: cannot read"]),
    Case("--set NAME VALUE in two words", "options", ["run", CTL, "--set", "kp", "1.5"],
         ["plateflow run: unexpected argument 1.5 (--set takes NAME=VALUE in one word: --set kp=1.5)"],
         absent=["usage:"]),
    Case("--log of neither .csv nor .mcap", "options", ["run", CTL, "--log", "{d}/run.txt"],
         ["--log {d}/run.txt: expected a file name ending in .csv or .mcap"]),
    Case("a circle too short to score", "accepted", ["run", SIM, "--set", "reference.kind=circle", "--duration", "3"],
         ["tracking error", "not scored: the run ends at 3.00 s, scoring starts at 10 s (after the first lap); "
          "run longer (--duration 20)"], status=0, absent=["nan"]),
    Case("--priority without --realtime", "accepted", ["run", CTL, "--priority", "50"], ["--priority goes with --realtime"]),
    Case("--log-rate that does not divide", "accepted", ["run", CTL, "--log-rate", "7", "--log", "{d}/o.csv"],
         ["--log-rate 7 Hz: expected a rate that divides the base rate 30 Hz"]),
    # --- unbounded before --------------------------------------------------------------------
    Case("include of /dev/zero", "unbounded", ["check", "{d}/g.yaml"], ["/dev/zero: not a regular file"],
         {"g.yaml": top("{include: /dev/zero}")}),
    Case("graph file over the size limit", "unbounded", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml: larger than the 1 MiB a graph file may be"],
         {"g.yaml": SMALL + "#" * (1 << 20) + "\n"}, absent=["{d}/g.yaml: {d}/g.yaml"]),
    Case("YAML alias bomb within the alias count: ten levels of ten", "unbounded", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:1: more than 1000000 YAML nodes once its aliases are expanded"],
         {"g.yaml": "rate: 10\na0: &a0 [x, x, x, x, x, x, x, x, x, x]\n"
                    + "".join(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 10))
                    + "blocks: {}\n"}),
    Case("YAML alias bomb", "unbounded", ["check", "{d}/g.yaml"],
         ["more than 100 YAML aliases"],
         {"g.yaml": "rate: 10\na0: &a0 [x, x, x, x, x, x, x, x, x]\n"
                    + "".join(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 13))
                    + "blocks: {}\n"}),
    Case("n: 1e8 on a vector block", "unbounded", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:6: lp.n: bad parameter: expected <= 100000, got 100000000"],
         {"g.yaml": SMALL.replace("n: 2", "n: 100000000")}),
    Case("delay of 1e9 ticks", "unbounded", ["check", "{d}/g.yaml"], ["d.ticks: bad parameter: expected <= 100000"],
         {"g.yaml": "rate: 10\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\nblocks:\n"
                    "  d: {type: delay, ticks: 1000000000}\nconnections: [u -> d.u, d.y -> y]\n"}),
    Case("a huge value in a message is cut", "unbounded", ["check", "{d}/g.yaml"],
         ["lp.tau: bad parameter: expected a number, got [0, 0, 0, 0", "... (40000 elements)"],
         {"g.yaml": SMALL.replace("tau: 0.1", "tau: [" + ", ".join(["0"] * 40000) + "]")}),
    # --- imprecise before --------------------------------------------------------------------
    Case("YAML control character", "imprecise", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:6: malformed YAML: control character '\\x07' at line 6, column 37 is not allowed"],
         {"g.yaml": SMALL.replace("tau: 0.1}", "tau: 0.1\x07}")}),
    Case("--set kp=fast blames --set", "imprecise", ["check", CTL, "--set", "kp=fast"],
         ["--set kp=fast: pid_x.kp: bad parameter"]),
    Case("missing include first", "imprecise", ["check", "{d}/g.yaml"],
         ["{d}/g.yaml:6: s: cannot read {d}/nope.yaml"],
         {"g.yaml": top("{include: nope.yaml}")}),
    # --- replay files ------------------------------------------------------------------------
    Case("replay: duplicated column", "replay", ["run", CTL, "--inputs", "{d}/in.csv"],
         ["{d}/in.csv:1: column X[0] appears twice (columns 2 and 3)"],
         {"in.csv": "t,X[0],X[0]\n0,0.1,0.2\n"}),
    Case("replay: header only", "replay", ["run", CTL, "--inputs", "{d}/in.csv"], ["{d}/in.csv: no rows after the header"],
         {"in.csv": "t,X[0],X[1],X[2],X[3]\n"}),
    Case("replay: t decreasing", "replay", ["run", CTL, "--inputs", "{d}/in.csv"],
         ["{d}/in.csv:4: t goes back (0.0333 after 0.0667)"],
         {"in.csv": "t,X[0],X[1],X[2],X[3]\n0,0,0,0,0\n0.0667,0,0,0,0\n0.0333,0,0,0,0\n"}),
    Case("replay: unreadable cell located", "replay", ["run", CTL, "--inputs", "{d}/in.csv"],
         ["{d}/in.csv:3: column X[0] (2): 'oops' is not a number (held at the last value)"],
         {"in.csv": "t,X[0],X[1],X[2],X[3]\n0,0.1,0,0,0\n0.0333,oops,0,0,0\n"}, status=0),
    Case("replay: not UTF-8", "replay", ["run", CTL, "--inputs", "{d}/in.csv"], ["{d}/in.csv:2: not UTF-8 text (byte 0xff)"],
         {"in.csv": b"t,X[0],X[1],X[2],X[3]\n0,\xff,0,0,0\n"}),
    Case("replay: a BOM before t", "replay", ["run", CTL, "--inputs", "{d}/in.csv", "--log", "{d}/o.csv"],
         ["300 ticks"], {"in.csv": "\ufeff" + (ROOT / "graphs/examples/step_replay.csv").read_text()}, status=0),
    Case("replay: --duration past its end", "replay",
         ["run", CTL, "--inputs", str(ROOT / "graphs/examples/step_replay.csv"), "--duration", "20"],
         ["--duration 20 s is longer than the replay (300 rows, 10 s): it ends there"], status=0),
    Case("replay: no t column", "replay", ["run", CTL, "--inputs", "{d}/in.csv"],
         ["{d}/in.csv:1: the first column must be t, got 'X[0]'"], {"in.csv": "X[0],t\n0,0\n"}),
    Case("replay: unknown column", "replay", ["run", CTL, "--inputs", "{d}/in.csv"],
         ["{d}/in.csv:1: column Y[0] is not an input of ball_on_plate_pid (inputs: X, r, q;"],
         {"in.csv": "t,Y[0]\n0,0\n"}),
    Case("replay: a missing file", "replay", ["run", CTL, "--inputs", "{d}/nope.csv"], ["--inputs {d}/nope.csv: no such file or folder"]),
    # --- other options -----------------------------------------------------------------------
    Case("--signals of an unknown signal", "options", ["run", CTL, "--signals", "nope.x", "--log", "{d}/o.csv"],
         ["--signals nope.x: no signal 'nope.x' in ball_on_plate_pid"]),
    Case("--seed on a graph without seeds", "options", ["run", CTL, "--seed", "3"], ["--seed: no block of"]),
    Case("analyze at a signal that is not there", "options", ["analyze", SIM, "--open-at", "ctl.nope.u"],
         ["ctl.nope.u"]),
    Case("analyze --op of a bad form", "options", ["analyze", SIM, "--open-at", "ctl.pid_x.u", "--op", "later"],
         ["--op later: expected home or sim:T"]),
    Case("a graph file that does not exist", "options", ["check", "{d}/nope.yaml"], ["{d}/nope.yaml: cannot read: No such file or directory"]),
    Case("a folder as a graph file", "options", ["check", "{d}"], ["{d}: not a regular file"]),
]


# The cases run one after another in children forked from one server process that has imported
# the CLI and what most commands load (numpy, python-control, the shipped loop's blocks, the
# compiler, the runner): each child is `plateflow ARGS` as a user runs it, its own process with
# its own status, output and peak memory (its rusage: the modules it shares with the server
# counted in, as a fresh process has them), without paying the interpreter's start and those
# imports 54 times (110 s of this suite on a 2-core host).
FORK_SERVER = r"""
import contextlib, io, json, os, select, signal, sys, time
import control, numpy, scipy.signal
import plateflow.runners.analysis.loop, plateflow.runners.recordings.csvfile, plateflow.runners.fixedrate.run
from plateflow.runners.cli import main

with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    main(["check", sys.argv[1]])  # the shipped loop's block modules, the compiler and the schema, loaded once

for line in sys.stdin:
    case = json.loads(line)
    r, w = os.pipe()
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        os.dup2(w, 1)
        os.dup2(w, 2)
        os.chdir(case["cwd"])
        sys.argv = ["plateflow", *case["argv"]]
        try:
            status = main()
        except SystemExit as e:
            status = e.code if isinstance(e.code, int) else 1
        except BaseException:
            import traceback
            traceback.print_exc()
            status = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    os.close(w)
    chunks, killed = [], False
    while True:
        left = case["limit"] - (time.monotonic() - t0)
        if left <= 0 and not killed:
            os.kill(pid, signal.SIGKILL)
            killed = True
        if select.select([r], [], [], max(left, 0.1))[0]:
            chunk = os.read(r, 65536)
            if not chunk:
                break
            chunks.append(chunk)
    os.close(r)
    _, status, usage = os.wait4(pid, 0)
    print(json.dumps([os.waitstatus_to_exitcode(status), b"".join(chunks).decode(errors="replace"),
                      time.monotonic() - t0, usage.ru_maxrss / 1024]), flush=True)
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case in its own folder, through the fork server; peak memory from each child's rusage."""
    import json

    dirs = [tmp_path_factory.mktemp(f"case{i}") for i in range(len(CASES))]
    server = subprocess.Popen([sys.executable, "-c", FORK_SERVER, SIM], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, cwd=ROOT)
    out = {}
    try:
        for case, d in zip(CASES, dirs):
            for name, text in case.files.items():
                (d / name).write_bytes(text if isinstance(text, bytes) else text.encode())
            argv = [a.replace("{d}", str(d)) for a in case.argv]
            server.stdin.write(json.dumps({"argv": argv, "cwd": str(d), "limit": TIME_LIMIT}) + "\n")
            server.stdin.flush()
            out[case.name] = (tuple(json.loads(server.stdout.readline())), d)
    finally:
        server.stdin.close()
        server.wait(timeout=60)
    return out


@pytest.mark.parametrize("case", CASES, ids=[f"{c.kind}: {c.name}" for c in CASES])
def test_case(results, case):
    (status, out, seconds, peak_mb), d = results[case.name]
    assert "Traceback" not in out, out
    assert status == case.status, out
    for w in case.words:
        assert w.replace("{d}", str(d)) in out, out
    for w in case.absent:
        assert w.replace("{d}", str(d)) not in out, out
    assert seconds < TIME_LIMIT and peak_mb < MEMORY_LIMIT_MB, (seconds, peak_mb)


def test_every_class_is_covered():
    kinds = {c.kind for c in CASES}
    assert kinds == {"traceback", "accepted", "unbounded", "imprecise", "replay", "options"}


@pytest.mark.parametrize("compiled", [False, True])
def test_a_non_finite_ik_input_is_a_zero_step_and_lapack_prints_nothing(compiled):
    """NaN, inf and 1e308 entries in J_r or the residual: the wrist IK returns a zero step, and
    nothing reaches the terminal (LAPACK's xerbla prints `** On entry to DLASCL ...` when it is
    handed a non-finite matrix). In a subprocess, so that the C library's own output is seen."""
    import subprocess
    import sys

    code = f"""
import numpy as np, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from conftest import make_block
from plateflow.registry import block_class
cls = block_class("wrist_ik")
b = cls("ik", 1 / 30, **({{}}))
b.compiled = {compiled}
b.configure()
J = np.random.default_rng(0).normal(size=(3, 6))
for bad in (np.nan, np.inf, -np.inf, 1e308):
    for which in ("J", "d"):
        Jb, d = J.copy(), np.array([0.01, -0.02, 0.0])
        (Jb if which == "J" else d)[1] = bad
        dq = b.output(d, Jb)
        assert np.all(np.isfinite(dq)), (bad, which, dq)
        if not np.isfinite(bad):
            assert np.all(dq == 0.0), (bad, which, dq)
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "ok\n" and r.stderr == ""


@pytest.mark.parametrize("flag", ["--log", "--plot"])
def test_an_output_path_that_cannot_be_written_is_refused_before_the_run(tmp_path, capsys, flag):
    """/proc takes no new file, whatever the access bits say to root: refused at once (exit 2,
    one line naming the flag and the path), before a tick of a run that would write it last."""
    from plateflow.runners.cli import main

    path = "/proc/x.csv" if flag == "--log" else "/proc/x.png"
    assert main(["run", str(ROOT / "graphs" / "sim_closed_loop.yaml"), "--duration", "600", flag, path]) == 2
    out, err = capsys.readouterr()
    assert f"{flag} {path}: cannot write there" in err and "Traceback" not in err
    assert "ticks" not in out  # no run report: nothing was simulated first


def test_plot_names_a_missing_log_and_names_its_figure_after_the_log(tmp_path, capsys, monkeypatch):
    """`plateflow plot nosuch.mcap`: one line, no errno; `plot sess.csv` writes sess.png (a
    second log's plot does not overwrite the first's)."""
    from plateflow.runners.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["plot", "nosuch.mcap"]) == 2
    err = capsys.readouterr().err
    assert "nosuch.mcap: no such file" in err and "Errno" not in err
    for name in ("first", "second"):
        assert main(["run", str(ROOT / "graphs" / "sim_closed_loop.yaml"), "--duration", "0.5", "--log", f"{name}.csv"]) == 0
        assert main(["plot", f"{name}.csv"]) == 0
        assert f"plot: {name}.png" in capsys.readouterr().out and (tmp_path / f"{name}.png").exists()


RATE_LIMIT = '''import plateflow


@plateflow.register("rate_limit_{tag}")
class RateLimit(plateflow.Block):
    """y moves toward u by at most r dt a tick."""
    inputs = (plateflow.Port("u", (), "*"),)
    outputs = (plateflow.Port("y", (), "*"),)
    params = (plateflow.Param("r", "float", 1.0, "rate"),)
{state}
    def output(self, u):
        step = max(-self.r * self.dt, min(self.r * self.dt, u - self.y_prev))
        self.y_prev += step
        return self.y_prev
'''


def _loop_with(tmp_path, tag, state=""):
    (tmp_path / "ratelimit.py").write_text(RATE_LIMIT.format(tag=tag, state=state))
    loop = (ROOT / "graphs" / "sim_closed_loop.yaml").read_text()
    loop = loop.replace("blocks:\n", f"imports: [ratelimit.py]\nblocks:\n  rl: {{type: rate_limit_{tag}}}\n", 1)
    loop = loop.replace("connections:\n", "connections:\n  - ball.on_plate -> rl.u\n", 1)
    loop = loop.replace("include: ball_on_plate_pose.yaml", f"include: {ROOT / 'graphs' / 'ball_on_plate_pose.yaml'}")
    (tmp_path / "loop.yaml").write_text(loop)
    return tmp_path / "loop.yaml"


def test_an_exception_inside_a_users_block_is_one_line_naming_the_block_its_line_and_the_tick(tmp_path, capsys):
    """A block that raises in its first tick (its rate r is 0 here, and it divides by it): `run`
    ends with one line (the block, its type, its file and line, the tick), exit 1, no traceback;
    the log is closed."""
    from plateflow.runners.cli import main

    loop = _loop_with(tmp_path, "divides", "    def reset(self):\n        self.y_prev = 1.0 / self.r\n")
    loop.write_text(loop.read_text().replace("rl: {type: rate_limit_divides}", "rl: {type: rate_limit_divides, r: 1.0}"))
    (tmp_path / "ratelimit.py").write_text((tmp_path / "ratelimit.py").read_text().replace(
        "        step = max(", "        step = 1.0 / (self.r - 1.0) + max("))
    assert main(["run", str(loop), "--log", str(tmp_path / "out.csv")]) == 1
    err = capsys.readouterr().err
    assert (f"error: block rl (rate_limit_divides, {tmp_path / 'ratelimit.py'}:14) raised ZeroDivisionError: "
            "float division by zero at tick 0 (t = 0 s)") in err and "Traceback" not in err, err
    assert (tmp_path / "out.csv").read_text().startswith("t,")


def test_an_attribute_read_before_reset_sets_it_is_a_load_error_not_a_run_time_one(tmp_path, capsys):
    """The issue's RateLimit, whose author forgot reset(): `check` and `run` refuse it at load,
    exit 2, with the file's line, the block and the attribute (before, `run` ended at tick 0 with
    an AttributeError)."""
    from plateflow.runners.cli import main

    loop = _loop_with(tmp_path, "forgot")
    for command in (["check", str(loop)], ["run", str(loop)]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert f"{loop}:" in err and "rl: block type rate_limit_forgot: output() reads self.y_prev, which neither " \
            "setup() nor reset() sets" in err and "Traceback" not in err, err


def test_a_declared_state_that_reset_does_not_set_is_a_load_error(tmp_path, capsys):
    from plateflow.runners.cli import main

    loop = _loop_with(tmp_path, "declared", '    state = (plateflow.State("y_prev"),)\n')
    assert main(["check", str(loop)]) == 2
    err = capsys.readouterr().err
    assert "rl" in err and "state y_prev declared but not set by reset()" in err and "Traceback" not in err
