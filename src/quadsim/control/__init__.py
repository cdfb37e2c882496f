"""Controllers (the seed's PD, PID, cascade, geometric, LQR): their configurations, their
registry and compiled dispatch, and the reference trajectories the tracking ones follow."""
