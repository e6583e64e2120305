"""auv_dive_control."""
