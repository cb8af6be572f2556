# Closed-loop simulation: graphs/ball_on_plate_pose.yaml, unchanged, between the plant and sensors.
# The plant is the rig's: the joints carry the plate's centre (plate_motion's default, centre:
# carried), and the pose IK keeps it at home. SPEC's own pipeline, the wrist alone, closes in
# graphs/sim_closed_loop_seed.yaml, with the gains it needs on this plant.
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
name: sim_closed_loop
doc: Ball-on-plate closed loop on the embedded simulator (deployed-like 30 Hz / 33 ms / 1 mm).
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
  ctl:       {include: ball_on_plate_pose.yaml, set: {plate_offset: $plate_offset, plate_rpy: $plate_rpy}}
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
