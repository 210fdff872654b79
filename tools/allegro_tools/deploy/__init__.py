"""Deployment on the robot PC: setpoint authentication (auth) and log rotation (log_rotation)."""
