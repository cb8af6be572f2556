# The controller file, unchanged, on the real arm: UR ROS 2 driver and ball tracker over DDS.
#
#   joints (/joint_states) --q--> ctl --q_target--> gate --q_cmd, send--> command (/scaled_joint_trajectory_controller/joint_trajectory)
#          \--q--> kin --R_WP, J_r--> estimator <--meas, seq-- ball (/ball/position, PointStamped in {P});  joints.qdot --> estimator
#   reference --r--> ctl;  estimator --X--> ctl;  joints.age, ball.age --> gate
#   status (the driver's robot mode, safety mode, program running) --> gate;  command.ready --> gate.link
#
# The gate bounds every command (step, speed, acceleration and jerk against the commands sent,
# joint limits, an envelope around home, the plate's tilt from its own kinematics), refuses to
# start away from home (unless --approach) or before the driver listens, holds on stale data or
# an arm that is not running normally, stops on a fault (deviation, path, stall, tilt held), and
# levels the plate when the run ends, within exit_limit. README: "Safety".
#
# Run: plateflow run graphs/robot_ros2.yaml --realtime [--duration S] [--rate 500] [--cpu 1 --priority 80]
# Against the emulator: plateflow emulate-robot (in another shell).
# The base rate is the controller's, 30 Hz; --rate 500 runs every block at 500 Hz.
name: robot_ros2
doc: Ball-on-plate controller on a UR7e over ROS 2 (DDS), with the safety gate.
rate: 30

params:                        # the plate mount, set once: the controller, the plant and the estimator share it
  plate_offset: [0, 0, 0.05]   # m, flange to plate centre in flange axes
  plate_rpy: [0, 0, 1.5707963267948966]   # rad, the plate's orientation on the flange

outputs:
  q: {shape: [6], unit: rad, doc: "measured joints"}
  q_cmd: {shape: [6], unit: rad, doc: "joint target sent"}
  X_est: {shape: [4], unit: [m, m, m/s, m/s]}
  mode: {unit: "1", doc: "0 waiting, 1 running, 2 holding, 3 approaching home, 4 leaving safe, 5 stopped"}

blocks:
  joints:    {type: ros2_joint_states, topic: /joint_states}
  ball:      {type: ros2_ball, topic: /ball/position, frame: plate}
  kin:       {type: kinematics, plate_offset: $plate_offset, plate_rpy: $plate_rpy}
  estimator: {type: ball_estimator, latency: 0.033, noise: 0.001, q_acc: 0.0002, tilt_rate: true}
  reference: {type: reference, kind: hold}
  ctl:       {include: ball_on_plate_pose.yaml, set: {plate_offset: $plate_offset, plate_rpy: $plate_rpy}}
  status:    {type: ros2_robot_status, namespace: /io_and_status_controller}
  gate:      {type: safety_gate, plate_rpy: $plate_rpy, plate_offset: $plate_offset, max_centre_shift: 0.05, joint_timeout: 0.1, ball_timeout: 0.25, ramp: 1.0, hold: last,
              max_step: 0.05, max_speed: 1.5, max_accel: 16.0, max_jerk: 10000.0, envelope: 0.5, max_tilt: 0.20,
              max_deviation: 0.25, path_tolerance: 0.03, path_lag: 0.15, stall_s: 0.5,
              start_tolerance: 0.25, start_tilt: 0.15, approach: false, approach_speed: 0.25,
              on_exit: level, exit_limit: 8.0, exit_speed: 0.5}
  command:   {type: ros2_joint_command, kind: trajectory, time_from_start: input}   # each point's time: the gate's interval

connections:
  - joints.q -> ctl.q
  - joints.q -> kin.q
  - kin.R_WP -> estimator.R_WP
  - kin.J_r -> estimator.J_r
  - joints.qdot -> estimator.qdot
  - ball.meas -> estimator.meas
  - ball.seq -> estimator.seq
  - estimator.X -> ctl.X
  - reference.r -> ctl.r
  - ctl.q_target -> gate.q_target
  - joints.q -> gate.q
  - joints.age -> gate.joint_age
  - ball.age -> gate.ball_age
  - status.robot_mode -> gate.robot_mode
  - status.safety_mode -> gate.safety_mode
  - status.program_running -> gate.program_running
  - command.ready -> gate.link
  - gate.q_cmd -> command.q
  - gate.send -> command.send
  - gate.interval -> command.interval
  - joints.q -> q
  - gate.q_cmd -> q_cmd
  - estimator.X -> X_est
  - gate.mode -> mode
