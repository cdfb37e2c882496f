"""Controllers (the seed's PD, PID, cascade, geometric) and reference trajectories."""
