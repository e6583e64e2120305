"""auv_dive_sim."""
