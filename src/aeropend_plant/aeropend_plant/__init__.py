"""Aeropendulum rigs, nonlinear model, identification, plant, motor and viz nodes."""
