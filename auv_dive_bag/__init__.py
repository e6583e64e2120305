"""auv_dive_bag."""
