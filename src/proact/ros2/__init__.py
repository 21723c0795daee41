"""PROACT on the wire: ROS 2 messages over Cyclone DDS (no rclpy), the robot file, the DDS
`RobotInterface`, `proact robot run|sim`, and trial logs as ROS 2 bags (MCAP).

Layer: the top of the robot-side stack. It may import everything below it (geometry, workspace,
robot, data, learning, planning, control, sim); `proact.study` does not import it.
"""
