"""The plant's rclpy nodes: plant, motor and viz, and ``rig_params`` (a rig as parameters).

They wrap the ROS-free model, motor and drawing modules at the package's top level.
"""
