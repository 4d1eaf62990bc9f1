"""What the robot perceives of its surroundings: markers on its targets, the thermal camera."""
