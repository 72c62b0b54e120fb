"""Operators that watch the robot and take over: simulated, SpaceMouse, keyboard, gamepad."""
