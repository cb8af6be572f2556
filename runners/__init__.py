"""plateflow.runners: the tools around the framework, one folder each.

    fixedrate/    the fixed-rate runner: the run loop, its simulated and wall clocks, the process's tuning
    recordings/   what a run writes and replays: CSV, MCAP, rosbag2, the ROS 2 topics, the Foxglove scene and live view
    analysis/     the graph linearised and the loop it closes measured: margins, poles, sweeps, zeros
    study/        many runs over parameters, seeds and scenarios on Dask, into Parquet; tuning with Optuna
    identify/     a model graph's parameters fitted to a recording, with intervals and an honest verdict
    ballplate/    the ball-on-plate application: a closed-loop run's recorder, metrics and plots
    docs/         what is written from the code: a graph's diagram and the documentation's reference pages
    cli/          the `plateflow` command, one module per command

Nothing here is imported by `import plateflow`; the analysis loads python-control when used.
"""
