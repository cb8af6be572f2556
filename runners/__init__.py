"""plateflow.runners: the tools around the framework.

    cli          the `plateflow` command
    run, clock   the fixed-rate loop on the simulated or the wall clock; realtime: process tuning
    csvio, draw  replay files and logs; DOT and Mermaid drawings
    analysis/    linearisation of a graph (linearize) and the loop's margins, poles and sweeps (loop)
    ballplate/   the ball-on-plate application: a closed-loop run's recorder, metrics and plots

Nothing here is imported by `import plateflow`; the analysis loads python-control when used.
"""
