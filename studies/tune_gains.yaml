# Gain search: kp and kd of the controller (graphs/ball_on_plate_pose.yaml) for the best worst-case
# circle over a camera one or two frames late (33 or 66 ms; the estimator assumes 33) and a solid
# or hollow ball, under the margins and the step's overshoot. `plateflow tune` writes the winner
# as an overrides file: plateflow run graphs/sim_closed_loop.yaml --set-file tuned.yaml
doc: Tune kp, kd for the worst circle over latency and ball type.
graph: graphs/sim_closed_loop.yaml
scenarios:
  circle: {reference.kind: circle, reference.amplitude: 0.08, reference.period: 10, duration: 20}
  step: {reference.kind: step, reference.amplitude: 0.10, duration: 8}
vary:                                           # the robustness set: every trial runs all of it
  camera.latency: {values: [0.033, 0.066]}
  ball.inertia: {choice: [solid, shell]}
sampling: grid
seeds: 1
metrics: [settling_s, overshoot_pct, rms_error_m]
margins: {open_at: [ctl.pid_x.u, ctl.pid_y.u]}
seed: 0
tune:
  params: {ctl.kp: [0.6, 2.5], ctl.kd: [0.3, 1.2]}
  objective: {metric: rms_error_m, scenario: circle}
  constraints:
    phase_margin_deg: ">= 45"
    gain_margin_db: ">= 6"
    peak_sensitivity: "<= 2"
    overshoot_pct: "<= 10"
    on_plate: always
  trials: 30
