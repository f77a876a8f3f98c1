"""Aeropendulum rigs, nonlinear model, identification, plant and motor nodes."""
