"""The world: scene files, obstacles, robot geometry, collision and clearance queries."""
