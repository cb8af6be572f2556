# Identify the rig's model from an emulator session: the emulator's own log (`plateflow
# emulate-robot --log emu.mcap`, what the emulated driver got and measured, on its clock) while
# graphs/identify_excitation.yaml ran against it. The model is the emulator's chain: the joint
# targets the driver received (/q_target), each moved over its time_from_start (/time_from_start). Window: the controlled part of
# the session, from the first target the driver received to before the gate takes the plate home at the end and the
# ball rolls free.
#   plateflow identify graphs/examples/identify_emulator.yaml
doc: the rig's camera latency, ball inertia and damping, servo bandwidth and plate offset, from the emulator's log
recording: emu.mcap
model: ../identify_rig.yaml
inputs: {q_cmd: /q_target, tfs: /time_from_start}   # the joint targets as the driver received them
compare:
  meas: {topic: /meas, weight: 1000, noise: 0.001}   # the tracker's ball positions (errors in mm), its noise 1 mm RMS
  q: {topic: /joint_states, weight: 1000}      # the measured joints: in mrad
set: {ball.x0: [0, 0, 0, 0], firmware.lookahead: 0}   # the ball at rest at the centre; the emulator's servo
with: {ball.inertia: custom, motion.centre: carried}   # the model the estimates belong to, for the other graphs
parameters:
  camera.latency: {start: 0.0333333333333, bounds: [0, 0.2], step: 0.0333333333333}   # whole frames
  ball.c: {start: 0.4, bounds: [0.05, 1.5]}
  ball.damping: {start: 0.0, bounds: [0.0, 1.0]}
  firmware.bandwidth: {start: 60, bounds: [5, 300]}
  motion.plate_offset[2]: {start: 0.05, bounds: [0.0, 0.2]}
windows: [[0, 24]]                             # s from the first joint target the driver received
windows_from: inputs                           # (the run may start a minute after the emulator: kernels compiling)
starts: 1
