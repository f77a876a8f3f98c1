"""Recorder, bag reader, QoS profiles and message helpers shared by the aeropend nodes."""
