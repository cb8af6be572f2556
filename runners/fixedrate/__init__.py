"""plateflow.runners.fixedrate: the fixed-rate runner.

    run             the run loop: a graph on a clock, fed from defaults or a replay, observed every N ticks
    clock           the simulated clock (as fast as possible) and the wall clock at a fixed rate
    realtime        the process for a wall-clock run: CPU affinity, real-time priority, GC, SIGINT/SIGTERM
    kernels_ahead   a real-time run that starts now: numba's cached kernels, or Python while they compile
"""
