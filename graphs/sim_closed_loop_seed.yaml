# SPEC's pipeline as written (graphs/ball_on_plate_pid.yaml: the wrist IK, q1-q3 held) closed
# around the rig's plant, where the wrist turns the plate about axes 0.15 m below its centre and
# the centre moves (plate_motion's default, centre: carried). The lever puts a right-half-plane
# zero in the plant at sqrt(g / L_e) = 7.43 rad/s (1.18 Hz), which caps the crossover of any
# controller near half of it: with the shipped gains (kp 1.3, kd 0.7) the loop keeps 13 deg and
# 1.5 dB and rings. These gains hold the margins on this plant (plateflow analyze, x and y alike):
#   camera and estimator latency   33 ms           66 ms           100 ms
#   phase / gain margin            56.2 / 7.64 dB  54.7 / 7.80 dB  53.5 / 8.13 dB
# at a crossover of 0.59 Hz, against 0.88 Hz for graphs/sim_closed_loop.yaml, whose pose IK turns
# the plate about its own centre, as SPEC assumes (its plant is centre: fixed), and so removes the zero.
#
#   reference --r--> ctl (controller) --q_target--> firmware --q, qdot, qddot--> motion --R, omega, alpha, a_O--> ball
#        estimator --X--^        ^--q-- firmware                                                          |
#        camera (latency, noise, dropouts) <---------------------- X (true) --------------------------------+
#        kin (R_WP, J_r from firmware.q) and firmware.qdot --> estimator (the tilt and its rate)
#
# Rates: firmware, plate motion and ball 500 Hz (the UR controller box; the ball integrates RK4 in
# 1 ms steps), camera, estimator and controller 30 Hz (the deployed rig). Base rate 1500 Hz: the
# lcm of them all. The run stops when the ball leaves the plate.
# Scenarios: --set reference.kind=circle (hold, step, circle, figure8, square), reference.amplitude,
# reference.period; camera.noise, camera.dropout, --seed.
name: sim_closed_loop_seed
doc: SPEC's wrist-only pipeline on the rig's plant, with gains that hold its margins there (30 Hz / 33 ms / 1 mm).
rate: 1500

params:                        # the plate mount, set once: the controller, the plant and the estimator share it
  plate_offset: [0, 0, 0.05]   # m, flange to plate centre in flange axes
  plate_rpy: [0, 0, 1.5707963267948966]   # rad, the plate's orientation on the flange

inputs: {}
outputs:
  X_true: {shape: [4], unit: [m, m, m/s, m/s], doc: "true ball state in {P}"}
  X_est: {shape: [4], unit: [m, m, m/s, m/s], doc: "estimated ball state"}
  r: {shape: [4], unit: [m, m, m/s, m/s]}
  q: {shape: [6], unit: rad}
  q_target: {shape: [6], unit: rad}
  on_plate: {unit: "1"}

blocks:
  reference: {type: reference, kind: step, amplitude: 0.10, t_start: 0.0, rate: 30}
  ctl:       {include: ball_on_plate_pid.yaml, set: {plate_offset: $plate_offset, plate_rpy: $plate_rpy, kp: 0.5, kd: 0.4}}
  firmware:  {type: arm_firmware, lookahead: 0.0333333333333, rate: 500}
  motion:    {type: plate_motion, plate_offset: $plate_offset, plate_rpy: $plate_rpy, rate: 500}
  ball:      {type: ball_on_plate, inertia: solid, radius: 0.02, size: 0.30, step: 0.001, rate: 500}
  camera:    {type: camera, latency: 0.033, noise: 0.001, dropout: 0.0, seed: 0, rate: 30}
  estimator: {type: ball_estimator, latency: 0.033, noise: 0.001, q_acc: 0.0002, tilt_rate: true, rate: 30}
  kin:       {type: kinematics, plate_offset: $plate_offset, plate_rpy: $plate_rpy, rate: 30}   # the estimator's plate tilt from the measured joints
  fell:      {type: stop, when: zero, message: the ball left the plate, rate: 500}

connections:
  - reference.r -> ctl.r
  - estimator.X -> ctl.X
  - firmware.q -> ctl.q
  - ctl.q_target -> firmware.q_target
  - firmware.q -> motion.q
  - firmware.qdot -> motion.qdot
  - firmware.qddot -> motion.qddot
  - motion.R_WP -> ball.R_WP
  - motion.omega -> ball.omega
  - motion.alpha -> ball.alpha
  - motion.a_O -> ball.a_O
  - ball.X -> camera.X
  - camera.meas -> estimator.meas
  - camera.seq -> estimator.seq
  - kin.R_WP -> estimator.R_WP
  - kin.J_r -> estimator.J_r
  - firmware.qdot -> estimator.qdot
  - firmware.q -> kin.q
  - ball.X -> X_true
  - estimator.X -> X_est
  - reference.r -> r
  - firmware.q -> q
  - ctl.q_target -> q_target
  - ball.on_plate -> on_plate
  - ball.on_plate -> fell.u
