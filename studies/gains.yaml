# The shipped loop's gains on a kp x kd grid: the step, the circle and the linear margins of
# each pair, over three camera seeds. `plateflow study studies/gains.yaml --plot plots/` draws a
# heatmap of each figure over the grid.
doc: kp x kd grid of the 30 Hz closed loop.
graph: graphs/sim_closed_loop.yaml
scenarios:
  step: {reference.kind: step, reference.amplitude: 0.10, duration: 8}
  circle: {reference.kind: circle, reference.amplitude: 0.08, reference.period: 10, duration: 20}
vary:
  ctl.kp: {range: [0.7, 2.2], count: 6}     # rad/m
  ctl.kd: {range: [0.4, 1.2], count: 5}     # rad s/m
sampling: grid
seeds: 3
metrics: [settling_s, overshoot_pct, rms_error_m, max_tilt_rad]
margins: {open_at: [ctl.pid_x.u, ctl.pid_y.u]}
