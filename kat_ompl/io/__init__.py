"""Files: trajectories (CSV and JSON)."""
