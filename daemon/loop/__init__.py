"""The fixed-rate control loop: clock, deadline scheduler, real-time set-up, systemd hooks."""
