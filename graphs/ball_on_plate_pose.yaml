# The ball-on-plate controller for the arm as it is: docs/pipeline.md's pipeline with stage 5 the
# plate-pose IK (stage 5b). The wrist alone turns the plate about axes 0.15 m below its centre;
# this IK moves all six joints so that the plate turns about its own centre, which stays at its
# home position. The rest is graphs/ball_on_plate_pid.yaml, SPEC's pipeline, unchanged.
#
#   X, r --> error --e_p[0], e_v[0]--> pid_x --u_x--+
#                  \-e_p[1], e_v[1]--> pid_y --u_y--+--> wiring --theta_tar--> residual --delta_theta--> ik
#   q ---> kin --R_WP----------------------------------------^-----------------^                          |
#            \--J, p, p_home, (q)-----------------------------------------------------------------------> ik
#   ik --dq--> clip --> lowpass --dq_f--> integrator (+ q) --> q_target
name: ball_on_plate_pose
doc: Ball-on-plate PID controller, the plate turned about its own centre by all six joints (pipeline stage 5b).
rate: 30                       # Hz: the deployed rig's controller rate

params:                        # shared by both axes (docs/pipeline.md stage 2), tuned on graphs/sim_closed_loop.yaml (the rig's plant)
  kp: 1.3                      # rad/m          (README: the figures, and why ki is 0)
  ki: 0.0                      # rad/(m s)
  kd: 0.7                      # rad s/m
  i_max: 0.05                  # m s, anti-windup clamp
  plate_offset: [0, 0, 0.05]   # m, flange to plate centre in flange axes: the plate mount, with
  plate_rpy: [0, 0, 1.5707963267948966]   # rad, the plate's orientation on the flange (one mount, every block)
  u_max: 0.15                  # rad, tilt command clip

inputs:
  X: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0], doc: "ball state (x, y, xdot, ydot) in {P}"}
  r: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0], doc: "reference in {P}"}
  q: {shape: [6], unit: rad, default: [0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 1.5707963267948966, 0],
      doc: "measured joints, UR order"}
outputs:
  q_target: {shape: [6], unit: rad, doc: "joint target streamed to the arm"}

blocks:
  error:      {type: tracking_error}
  pid_x:      {type: pid, kp: $kp, ki: $ki, kd: $kd, i_max: $i_max, u_max: $u_max}
  pid_y:      {type: pid, kp: $kp, ki: $ki, kd: $kd, i_max: $i_max, u_max: $u_max}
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
  - pid_x.u -> wiring.u_x
  - pid_y.u -> wiring.u_y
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
