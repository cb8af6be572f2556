# Identify the rig's model from identify_session.mcap: a 20 s chirp of the closed loop recorded on
# the simulator with known "true" values (camera 2 frames late, a shell ball c = 2/3, rolling
# damping 0.05 1/s, joint servos at 40 rad/s, the plate 0.08 m off the flange), to be found
# again from the model's defaults. plateflow identify graphs/examples/identify.yaml
doc: the rig's camera latency, ball inertia and damping, servo bandwidth and plate offset
recording: identify_session.mcap
model: ../identify_rig.yaml
inputs: {q_cmd: /q_cmd}                        # the joint targets streamed to the arm
compare:
  meas: {topic: /meas, weight: 1000, noise: 0.001}   # the camera's ball positions (errors in mm), its noise 1 mm RMS
  q: {topic: /joint_states, weight: 1000}      # the measured joints: in mrad
set: {ball.x0: [0, 0, 0, 0]}                   # the ball at rest at the centre when the recording starts
with: {ball.inertia: custom, motion.centre: carried}   # what makes ball.c and the offset apply in the other graphs
parameters:
  camera.latency: {start: 0.0333333333333, bounds: [0, 0.2], step: 0.0333333333333}   # whole frames
  ball.c: {start: 0.4, bounds: [0.05, 1.5]}
  ball.damping: {start: 0.0, bounds: [0.0, 1.0]}
  firmware.bandwidth: {start: 60, bounds: [5, 300]}
  motion.plate_offset[2]: {start: 0.05, bounds: [0.0, 0.2]}
windows: [[0, 20]]
starts: 1
