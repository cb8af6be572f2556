# yaml-language-server: $schema=../../graph.schema.json
# The shipped controller with a slew-rate limit on the joint target it streams, using a block
# type defined in this folder's own Python file.
#
#   X, r, q --> ctl (graphs/ball_on_plate_pid.yaml) --q_target--> slew --> q_target
name: slew_limited_controller
doc: The ball-on-plate controller, its joint target slew-rate limited by a user-defined block.
rate: 30
imports: [./slew_limiter.py]

inputs:
  X: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0]}
  r: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0]}
  q: {shape: [6], unit: rad, default: [0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 1.5707963267948966, 0]}
outputs:
  q_target: {shape: [6], unit: rad}

blocks:
  ctl:  {include: ../../graphs/ball_on_plate_pid.yaml}
  slew: {type: slew_limiter, n: 6, max_rate: 0.5}      # rad/s on every joint

connections:
  - X -> ctl.X
  - r -> ctl.r
  - q -> ctl.q
  - ctl.q_target -> slew.u
  - slew.y -> q_target
