# The robot side for graphs/robot_ros2.yaml, over the same DDS topics: the UR driver (joint
# targets in, /joint_states out at 500 Hz, joints in a rotated order) and the ball tracker
# (PointStamped at 30 Hz), driven by the simulator's firmware, plate-motion, ball and camera
# blocks, and the driver's status topics (robot mode, safety mode, program running). Run: plateflow emulate-robot [--log emu.csv --log-rate 100]. The firmware interpolates
# each target over its message's time_from_start, as the driver's trajectory controller does
# (a client that leaves it 0: over the period the targets arrive at), at 30 Hz or 500 Hz alike.
# `plateflow emulate-robot --fault NAME` plays a faulty driver or tracker (--help lists them).
name: robot_emulator
doc: UR7e driver and ball tracker emulated over DDS by the simulator's blocks.
rate: 1500

params:                        # the plate mount, set once: the controller, the plant and the estimator share it
  plate_offset: [0, 0, 0.05]   # m, flange to plate centre in flange axes
  plate_rpy: [0, 0, 1.5707963267948966]   # rad, the plate's orientation on the flange

outputs:
  X_true: {shape: [4], unit: [m, m, m/s, m/s]}
  q: {shape: [6], unit: rad}
  q_target: {shape: [6], unit: rad}
  time_from_start: {unit: s, doc: "the newest target's time_from_start (NaN: none yet)"}
  on_plate: {unit: "1"}
  meas: {shape: [2], unit: m, doc: "the camera's ball position in {P}, as the tracker publishes it"}

blocks:
  command:   {type: ros2_joint_command_source, kind: trajectory, rate: 500}
  firmware:  {type: arm_firmware, lookahead: 0, time_from_start: input, rate: 500}
  motion:    {type: plate_motion, plate_offset: $plate_offset, plate_rpy: $plate_rpy, rate: 500}
  ball:      {type: ball_on_plate, inertia: solid, radius: 0.02, size: 0.30, step: 0.001, rate: 500}
  camera:    {type: camera, latency: 0.033, noise: 0.001, dropout: 0.0, seed: 0, rate: 30}
  states:    {type: ros2_joint_states_pub, rate: 500}
  tracker:   {type: ros2_ball_pub, rate: 30}
  status:    {type: ros2_robot_status_pub, rate: 30}

connections:
  - command.q_target -> firmware.q_target
  - command.time_from_start -> firmware.time_from_start
  - firmware.q -> motion.q
  - firmware.qdot -> motion.qdot
  - firmware.qddot -> motion.qddot
  - motion.R_WP -> ball.R_WP
  - motion.omega -> ball.omega
  - motion.alpha -> ball.alpha
  - motion.a_O -> ball.a_O
  - ball.X -> camera.X
  - firmware.q -> states.q
  - firmware.qdot -> states.qdot
  - command.received -> states.commanded
  - camera.meas -> tracker.meas
  - camera.seq -> tracker.seq
  - command.received -> tracker.commanded
  - command.received -> status.commanded
  - ball.X -> X_true
  - firmware.q -> q
  - command.q_target -> q_target
  - command.time_from_start -> time_from_start
  - ball.on_plate -> on_plate
  - camera.meas -> meas
