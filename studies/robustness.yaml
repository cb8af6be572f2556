# Robustness of the shipped gains (graphs/ball_on_plate_pose.yaml, in the 30 Hz closed loop) to
# what the rig may really be: a camera later than the estimator assumes, noisier, dropping
# frames, and a hollow ball instead of a solid one. The estimator keeps its own assumptions
# (33 ms, 1 mm, a solid ball): the controller does not know the truth.
doc: Robustness of the default gains to latency, noise, dropout and ball type.
graph: graphs/sim_closed_loop.yaml
scenarios:
  step: {reference.kind: step, reference.amplitude: 0.10, duration: 10}
  circle: {reference.kind: circle, reference.amplitude: 0.08, reference.period: 10, duration: 20}
vary:
  camera.latency: {values: [0.033, 0.066, 0.1]}    # s, rounded to whole 30 Hz frames
  camera.noise: {values: [0.001, 0.002]}           # m
  camera.dropout: {values: [0.0, 0.2]}             # probability a frame is lost
  ball.inertia: {choice: [solid, shell]}
sampling: grid
seeds: 3
metrics: [settling_s, overshoot_pct, rms_error_m, max_error_m, max_tilt_rad]
