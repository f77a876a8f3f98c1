"""The rclpy runtime every aeropend node shares, one role per module.

``spin`` (the shared ``main()`` and executor loop), ``params`` (validated parameters),
``inputs`` (guarded subscriptions, sim time from a node's own inputs), ``status``
(throttled warnings, state changes, diagnostics), ``matching`` (QoS compatibility),
``isolation`` (localhost and a claimed domain), ``qos`` (the profiles), ``messages``
(stamped messages and their fillers) and ``topic_selection`` (what "every topic" is).
These import rclpy; the ROS-free helpers live at the package's top level.
"""
