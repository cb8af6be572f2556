# A session on the arm made for identification: graphs/robot_ros2.yaml, unchanged but for its
# reference, a chirp of the ball's target (a 0.03 m circle whose frequency rises from 0.1 to
# 0.8 Hz over 20 s), behind the same safety gate and within every one of its bounds: on the
# simulator the same chirp tilts the plate at most 7.0 deg (the gate's max_tilt is 11.5 deg)
# and moves no joint faster than 1.2 rad/s (max_speed 1.5). Record it, then identify (docs/guides/identification.md):
#
#   plateflow run graphs/identify_excitation.yaml --realtime --duration 25 --log session.mcap \
#       --signals q_cmd=robot.gate.q_cmd,q=robot.joints.q,meas=robot.ball.meas
name: identify_excitation
doc: The robot graph with a chirp reference, for a session to identify the rig's model from.
rate: 30

outputs:
  q: {shape: [6], unit: rad, doc: "measured joints"}
  q_cmd: {shape: [6], unit: rad, doc: "joint target sent"}
  mode: {unit: "1", doc: "the safety gate's mode"}

blocks:
  robot: {include: robot_ros2.yaml, set: {reference.kind: chirp, reference.amplitude: 0.03, reference.period: 10.0,
                                         reference.chirp_hz: 0.8, reference.chirp_s: 20.0}}

connections:
  - robot.q -> q
  - robot.q_cmd -> q_cmd
  - robot.mode -> mode
