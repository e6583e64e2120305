"""auv_dive_campaign."""
