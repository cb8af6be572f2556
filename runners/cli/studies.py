"""`plateflow study` and `plateflow tune`: many runs on a Dask cluster, and gain search with Optuna."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from .options import UsageError, _writable, change_text, set_file_mapping, write_whole


def _study_client(args, study):
    from plateflow.runners.study.engine import client_for

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected 1 or more")
    scheduler = args.scheduler or study.scheduler
    try:
        client = client_for(scheduler, args.workers, dashboard=not args.no_dashboard)
    except (OSError, TimeoutError, ValueError) as e:
        raise UsageError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: "
                         + "; ".join(str(e).splitlines())[:200] + ")") from None
    if client.dashboard_link and not args.no_dashboard:
        print(f"dashboard: {client.dashboard_link}", file=sys.stderr)
    return client

def cmd_study(args) -> int:
    from plateflow.runners.study import report
    from plateflow.runners.study.engine import close, run_study
    from plateflow.runners.study.spec import StudyError, load_study

    try:
        study = load_study(args.study, set_file=set_file_mapping(args.set_file) if args.set_file else None)
    except StudyError as e:
        raise UsageError(str(e)) from None
    out = args.out or f"{Path(args.study).stem}.results"
    if not args.summary:
        print(f"study {study.path}: {len(study.cells)} parameter sets x {len(study.scenarios)} scenarios x "
              f"{study.seeds} seeds = {study.runs} runs" + (" (and the margins of each set)" if study.margins else "")
              + f", into {out}", file=sys.stderr)
        client = _study_client(args, study)
        try:
            res = run_study(study, out, client, progress=sys.stderr.isatty() or args.progress)
        finally:
            close(client)
        print(f"{res.runs} runs in {res.wall_s:.1f} s ({res.runs / max(res.wall_s, 1e-9):.1f} runs/s)"
              + (f", {res.skipped} already in {out}" if res.skipped else "") + (f", {res.analysed} analyses" if res.analysed else ""))
        for reason, n in res.why.items():
            print(f"  {n} runs again: {reason}")
        if res.interrupted:
            print(f"interrupted: rerun the same command to do the rest ({out} keeps every finished batch)")
            return 130
    if args.plot:
        for path in report.plot(study, out, args.plot):
            print(f"plot: {path}")
    print(report.summary(study, out))
    failed = report.failed_rows(study, out)
    if failed:
        print(f"plateflow study: {failed} runs failed (the reasons above); a rerun tries them again", file=sys.stderr)
        return 1
    return 0

def cmd_tune(args) -> int:
    import yaml

    from plateflow.runners.study.engine import close
    from plateflow.runners.study.spec import StudyError, load_study
    from plateflow.runners.study.tune import load_tuning, robustness_table, shown, tune, violated

    try:
        study = load_study(args.study)
        if study.tune is None:
            raise StudyError(f"{args.study}: no tune: section (params:, objective:, constraints:, trials:)")
        tuning = load_tuning(study, study.tune)
    except StudyError as e:
        raise UsageError(str(e)) from None
    if args.trials is not None:
        if args.trials < 1:
            raise UsageError(f"--trials {args.trials}: expected 1 or more")
        tuning.trials = args.trials
    _writable(args.out, "--out")
    per_trial = len(study.cells) * len(study.scenarios) * study.seeds
    print(f"tune {study.path}: {', '.join(tuning.params)} over {len(study.cells)} cells x {len(study.scenarios)} scenarios "
          f"x {study.seeds} seeds = {per_trial} runs a trial" + (" and the margins of each cell" if study.margins else "")
          + f"; {tuning.trials} trials", file=sys.stderr)
    client = _study_client(args, study)
    try:
        _, best = tune(study, tuning, client, seed=study.seed, log=lambda line: print(line, flush=True))
        if best is None:
            print("no trial met every constraint: nothing written")
            return 1
        values = {k: float(v) for k, v in best.params.items()}
        print(f"best trial {best.number}: " + ", ".join(f"{k}={v:.4g}" for k, v in values.items())
              + "; its whole robustness set again, from scratch, beside the defaults:")
        table, figures = robustness_table(study, tuning, client, {"defaults": {}, "tuned": values})
    finally:
        close(client)
    print(table)
    d, t = figures["defaults"]["objective"], figures["tuned"]["objective"]
    broken = violated(figures["defaults"], tuning)
    if broken:
        print("the defaults are infeasible on this set: " + "; ".join(broken)
              + f"; tuned meets every constraint (worst {tuning.metric} {shown(t, tuning.metric)})")
    elif math.isfinite(d) and math.isfinite(t):
        show = lambda v: shown(v, tuning.metric)  # noqa: E731
        verdict = "beats" if t < d else "matches" if t == d else "does not beat"
        print(f"tuned {verdict} the defaults: worst {tuning.metric} {show(t)} against {show(d)}{change_text(d, t)}")
    write_whole(args.out, f"# plateflow tune {args.study}: trial {best.number}; use with plateflow run GRAPH --set-file "
                f"{args.out}\n" + yaml.safe_dump(values, sort_keys=False))
    print(f"overrides: {args.out}")
    return 0


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = command("study", ["plateflow study studies/robustness.yaml", "plateflow study studies/gains.yaml --plot plots/",
                          "plateflow study studies/gains.yaml --summary",
                          "plateflow study studies/robustness.yaml --set-file identified.yaml",
                          "plateflow study studies/robustness.yaml --scheduler tcp://10.0.0.5:8786"])
    p.add_argument("study", help="a study file (studies/*.yaml: graph, scenarios, vary, seeds, metrics)")
    p.add_argument("--set-file", metavar="FILE.yaml",
                   help="overrides from a YAML mapping NAME: VALUE (as plateflow identify and tune write) over the "
                        "study file's set:; the scenarios' and the varied values still win")
    p.add_argument("--out", metavar="DIR", help="the results folder of Parquet files (default: STUDY.results); a rerun "
                                                "does only the runs not yet there")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster (tcp://host:8786; default: the study "
                                                          "file's, else a LocalCluster with a worker per core)")
    p.add_argument("--workers", type=int, metavar="N", help="the LocalCluster's worker processes (default: one per core)")
    p.add_argument("--summary", action="store_true", help="no runs: the summary (and with --plot the plots) of what the "
                                                          "results folder holds")
    p.add_argument("--plot", metavar="DIR", help="also draw each metric against each varied parameter into DIR")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    p.add_argument("--no-dashboard", action="store_true", help="start the LocalCluster without its dashboard")
    p.set_defaults(fn=cmd_study)

    p = command("tune", ["plateflow tune studies/tune_gains.yaml",
                         "plateflow run graphs/sim_closed_loop.yaml --set-file tuned.yaml --set reference.kind=circle"])
    p.add_argument("study", help="a study file with a tune: section (the robustness set is its vary:)")
    p.add_argument("--out", metavar="FILE.yaml", default="tuned.yaml", help="the overrides file of the best trial "
                                                                             "(default tuned.yaml)")
    p.add_argument("--trials", type=int, metavar="N", help="trials (default: the file's)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster (default: a LocalCluster)")
    p.add_argument("--workers", type=int, metavar="N", help="the LocalCluster's worker processes (default: one per core)")
    p.add_argument("--no-dashboard", action="store_true", help="start the LocalCluster without its dashboard")
    p.set_defaults(fn=cmd_tune)
