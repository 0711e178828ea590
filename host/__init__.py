"""Host: the emulated robot, the pilot console, the robot link, logs and missions."""
