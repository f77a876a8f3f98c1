"""Aeropendulum rigs, nonlinear model, identification, plant, motor and viz nodes.

The top level is ROS-free (``rig``, ``model``, ``identification``, ``motor``,
``drawing``, ``pacing``: the plant node's pacing and states); ``nodes/`` holds the rclpy
nodes that wrap it (plant, motor, viz) and ``rig_params`` (a rig declared as ROS
parameters).
"""
