"""The UR controller's robot and safety modes, and what the safety gate makes of them.

The numbers are ur_dashboard_msgs' RobotMode and SafetyMode constants (the UR RTDE values).
"""

import math

ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF", 4: "POWER_ON",
               5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}
SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
                6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT",
                10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE", 12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
                13: "SYSTEM_THREE_POSITION_ENABLING_STOP"}
RUNNING, NORMAL = 7, 1


def arm_state_problem(robot_mode: float, safety_mode: float, program_running: float) -> str | None:
    """A line naming what the arm reports other than running, normal and program running, or
    None. NaN is a topic not (yet) published: no news, not a problem."""
    problems = []
    if not math.isnan(robot_mode) and robot_mode != RUNNING:
        problems.append(f"robot mode {ROBOT_MODES.get(int(robot_mode), int(robot_mode))}")
    if not math.isnan(safety_mode) and safety_mode != NORMAL:
        problems.append(f"safety mode {SAFETY_MODES.get(int(safety_mode), int(safety_mode))}")
    if not math.isnan(program_running) and program_running != 1.0:
        problems.append("the robot program is not running")
    return "the arm reports " + ", ".join(problems) if problems else None
