"""lerobot-sirius: human-in-the-loop robot learning during deployment, on LeRobot."""
