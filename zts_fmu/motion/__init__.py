"""Motion along a path: profiles of the arc length, Cartesian paths, kinematics and hard limits."""
