# The controller of ball_on_plate_pid.yaml plus a feed-forward tilt per axis from the reference's
# acceleration: u_ff = -a_ref / (g / (1 + c)), the tilt whose rolling acceleration is a_ref (sign
# as the PID's u). It is summed with the PID's output, and the tilt clip acts on the sum.
#
#   X, r --> error --e_p[0], e_v[0]--> pid_x --+--> sum_x --> tilt_x --u_x--+
#   a_ref --> ff --y[0]------------------------+                            |
#                \--y[1]------------------------+                            |
#   X, r --> error --e_p[1], e_v[1]--> pid_y --+--> sum_y --> tilt_y --u_y--+--> wiring --> residual --> ik
#   q ---> kin --R_WP----------------------------------------^-----------------^                          |
#            \--J, p, p_home, (q)-----------------------------------------------------------------------> ik
#   ik --dq--> clip --> lowpass --dq_f--> integrator (+ q) --> q_target
name: ball_on_plate_ff
doc: Ball-on-plate PID controller with reference acceleration feed-forward, one tick per camera-rate sample.
rate: 30                       # Hz: the deployed rig's controller rate

params:                        # shared by both axes (docs/pipeline.md stage 2), tuned on graphs/sim_closed_loop.yaml
  kp: 1.3                      # rad/m          (README: the figures, and why ki is 0)
  ki: 0.0                      # rad/(m s)
  kd: 0.7                      # rad s/m
  i_max: 0.05                  # m s, anti-windup clamp
  plate_offset: [0, 0, 0.05]   # m, flange to plate centre in flange axes: the plate mount, with
  plate_rpy: [0, 0, 1.5707963267948966]   # rad, the plate's orientation on the flange (one mount, every block)
  u_max: 0.15                  # rad, tilt command clip (on the sum of PID and feed-forward)
  ff_gain: -0.14271            # rad per m/s^2: -(1 + c) / g for a solid ball (c = 2/5, g = 9.81 m/s^2)

inputs:
  X: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0], doc: "ball state (x, y, xdot, ydot) in {P}"}
  r: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0], doc: "reference in {P}"}
  a_ref: {shape: [2], unit: m/s^2, default: [0, 0], doc: "reference acceleration in {P}"}
  q: {shape: [6], unit: rad, default: [0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 1.5707963267948966, 0],
      doc: "measured joints, UR order"}
outputs:
  q_target: {shape: [6], unit: rad, doc: "joint target streamed to the arm"}

blocks:
  error:      {type: tracking_error}
  pid_x:      {type: pid, kp: $kp, ki: $ki, kd: $kd, i_max: $i_max, u_max: 10.0}   # the clip is after the sum
  pid_y:      {type: pid, kp: $kp, ki: $ki, kd: $kd, i_max: $i_max, u_max: 10.0}
  ff:         {type: gain, shape: [2], k: $ff_gain, unit: rad}
  sum_x:      {type: sum}
  sum_y:      {type: sum}
  tilt_x:     {type: clip, n: 0, limit: $u_max}
  tilt_y:     {type: clip, n: 0, limit: $u_max}
  kin:        {type: kinematics, plate_offset: $plate_offset, plate_rpy: $plate_rpy}
  wiring:     {type: wiring}
  residual:   {type: rotation_residual, mode: subtract}
  ik:         {type: plate_pose_ik, sigma_min: 0.05, damping: 0.05}   # all six joints: the plate's pose
  clip:       {type: clip, n: 6, limit: 0.05, mode: scale}   # rad per tick, the step scaled whole: its direction kept
  lowpass:    {type: lowpass, n: 6, tau: 0.02}        # s
  integrator: {type: integrator}

connections:
  - X -> error.X
  - r -> error.r
  - error.e_p[0] -> pid_x.e_p
  - error.e_v[0] -> pid_x.e_v
  - error.e_p[1] -> pid_y.e_p
  - error.e_v[1] -> pid_y.e_v
  - q -> kin.q
  - a_ref -> ff.u
  - pid_x.u -> sum_x.a
  - ff.y[0] -> sum_x.b
  - sum_x.y -> tilt_x.u
  - tilt_x.y -> wiring.u_x
  - pid_y.u -> sum_y.a
  - ff.y[1] -> sum_y.b
  - sum_y.y -> tilt_y.u
  - tilt_y.y -> wiring.u_y
  - kin.R_WP -> wiring.R_WP
  - wiring.theta_tar -> residual.theta_tar
  - kin.R_WP -> residual.R_WP
  - kin.R_home -> residual.R_ref
  - residual.delta_theta -> ik.delta_theta
  - kin.J -> ik.J
  - kin.p -> ik.p
  - kin.p_home -> ik.p_ref
  - q -> ik.q
  - ik.dq -> clip.u
  - clip.y -> lowpass.u
  - q -> integrator.q
  - lowpass.y -> integrator.dq
  - integrator.q_target -> q_target
