"""plateflow.blocks: the block contract (`core`) and the block library.

    control/  the controller's stages (docs/pipeline.md) and generic control blocks
    rig/      the ball-on-plate rig: plant, arm firmware, camera, estimator, reference
    ros2/     ROS 2 over DDS: joint states, ball, joint commands, and the safety gate
    models/   the UR7e URDF and the script that makes it from the DH table

`BUILTIN` maps each YAML type name to the module that defines it; a module is imported the
first time a graph names one of its types (plateflow.registry), so a controller graph never
loads DDS. A block type of your own is a class with @plateflow.register in your own module,
named by a graph's `imports:` or by an entry point in the `plateflow.blocks` group.
"""

BUILTIN: dict[str, str] = {
    # the controller's stages and generic blocks
    "tracking_error": "control.tracking_error",
    "pid": "control.pid",
    "wiring": "control.wiring",
    "rotation_residual": "control.rotation_residual",
    "wrist_ik": "control.wrist_ik",
    "plate_pose_ik": "control.plate_pose_ik",
    "clip": "control.clip",
    "deadband": "control.deadband",
    "lowpass": "control.lowpass",
    "integrator": "control.integrator",
    "kinematics": "control.kinematics",
    "delay": "control.delay",
    "gain": "control.gain",
    "sum": "control.summing",
    "lti": "control.lti",
    "transfer_function": "control.transfer_function",
    "lead_lag": "control.lead_lag",
    "notch": "control.notch",
    "biquad": "control.biquad",
    "sample_hold": "control.sample_hold",
    "rate_limiter": "control.rate_limiter",
    "saturation": "control.saturation",
    "discrete_derivative": "control.discrete_derivative",
    "stop": "control.stop",
    # the rig
    "ball_on_plate": "rig.ball_on_plate",
    "arm_firmware": "rig.arm_firmware",
    "plate_motion": "rig.plate_motion",
    "camera": "rig.camera",
    "reference": "rig.reference",
    "ball_estimator": "rig.ball_estimator",
    # ROS 2
    "safety_gate": "ros2.safety_gate",
    "ros2_joint_states": "ros2.joint_states",
    "ros2_joint_states_pub": "ros2.joint_states",
    "ros2_ball": "ros2.ball",
    "ros2_ball_pub": "ros2.ball",
    "ros2_ball_state": "ros2.ball",
    "ros2_joint_command": "ros2.command",
    "ros2_joint_command_source": "ros2.command",
    "ros2_robot_status": "ros2.robot_status",
    "ros2_robot_status_pub": "ros2.robot_status",
}
