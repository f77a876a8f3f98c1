"""The tool nodes of aeropend_msgs_util: recorder, replay and bridge.

Each ``*_node`` module holds one node class and a short ``main()`` (the console scripts
of setup.py); ``replay`` is the replay engine the replay node and re-evaluation run.
"""
