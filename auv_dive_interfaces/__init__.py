"""auv_dive_interfaces."""
