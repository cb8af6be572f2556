# The rig's model for identification (plateflow identify): the recorded joint commands through the
# arm's firmware, the plate's motion, the rolling ball and the camera, to the two things a session
# records of the rig itself: the measured joints and the camera's ball positions.
#
#   q_cmd (recorded) --> firmware --q, qdot, qddot--> motion --R, omega, alpha, a_O--> ball --X--> camera --> meas
#   tfs (recorded) ----/    +--> q
#
# tfs, each target's time_from_start as the driver received it (the emulator logs it as
# /time_from_start): the firmware moves each target over it, as the driver does; not recorded
# (0, the default, or NaN), over firmware.lookahead (0: the period the targets arrive at).
# The parameters plateflow identify fits are these blocks' own (dotted names): camera.latency,
# ball.c (with ball.inertia: custom), ball.damping, firmware.bandwidth, motion.plate_offset[2].
# Rates as in graphs/sim_closed_loop.yaml: the UR controller box at 500 Hz, the camera at 30 Hz.
name: identify_rig
doc: The rig's plant from recorded joint commands to measured joints and camera positions.
rate: 1500

inputs:
  q_cmd: {shape: [6], unit: rad, default: [0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0], doc: "joint targets as streamed to the arm"}
  tfs: {unit: s, default: 0.0, doc: "each target's time_from_start (0 or NaN: not recorded)"}
outputs:
  q: {shape: [6], unit: rad, doc: "the firmware's joint positions (as the driver reports them)"}
  meas: {shape: [2], unit: m, doc: "the camera's ball position in {P}"}

blocks:
  firmware: {type: arm_firmware, lookahead: 0.0333333333333, bandwidth: 60.0, time_from_start: input, rate: 500}
  motion:   {type: plate_motion, plate_offset: [0, 0, 0.05], plate_rpy: [0, 0, 1.5707963267948966], centre: carried, rate: 500}
  ball:     {type: ball_on_plate, inertia: custom, c: 0.4, damping: 0.0, radius: 0.02, size: 0.30, step: 0.001, rate: 500}
  camera:   {type: camera, latency: 0.033, noise: 0.0, dropout: 0.0, rate: 30}

connections:
  - q_cmd -> firmware.q_target
  - tfs -> firmware.time_from_start
  - firmware.q -> motion.q
  - firmware.qdot -> motion.qdot
  - firmware.qddot -> motion.qddot
  - motion.R_WP -> ball.R_WP
  - motion.omega -> ball.omega
  - motion.alpha -> ball.alpha
  - motion.a_O -> ball.a_O
  - ball.X -> camera.X
  - firmware.q -> q
  - camera.meas -> meas
