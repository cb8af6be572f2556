# The same loop as sim_closed_loop.yaml at the rates a faster rig runs: controller, reference and
# estimator 100 Hz, camera 60 Hz (33 ms latency: two frames), firmware look-ahead one controller
# period. The controller file is included unchanged, at 100 Hz (its gains are continuous-time).
# Base rate 1500 Hz: the lcm of 500, 100 and 60.
name: sim_closed_loop_100hz
doc: The closed loop of sim_closed_loop.yaml with the controller at 100 Hz and a 60 Hz camera (33 ms, 1 mm).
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
  reference: {type: reference, kind: step, amplitude: 0.10, t_start: 0.0, rate: 100}
  ctl:       {include: ball_on_plate_pose.yaml, rate: 100, set: {plate_offset: $plate_offset, plate_rpy: $plate_rpy}}
  firmware:  {type: arm_firmware, lookahead: 0.01, rate: 500}
  motion:    {type: plate_motion, plate_offset: $plate_offset, plate_rpy: $plate_rpy, rate: 500}
  ball:      {type: ball_on_plate, inertia: solid, radius: 0.02, size: 0.30, step: 0.001, rate: 500}
  camera:    {type: camera, latency: 0.033, noise: 0.001, dropout: 0.0, seed: 0, rate: 60}
  estimator: {type: ball_estimator, latency: 0.033, noise: 0.001, q_acc: 0.0002, tilt_rate: true, rate: 100}
  kin:       {type: kinematics, plate_offset: $plate_offset, plate_rpy: $plate_rpy, rate: 100}   # the estimator's plate tilt from the measured joints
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
