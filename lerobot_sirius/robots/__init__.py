"""Robots for the record loop: a LeRobot ``Robot`` over robosuite, and the episodic-robot protocol."""

from lerobot_sirius.robots.episodic import EpisodicRobot
from lerobot_sirius.robots.robosuite_robot import RobosuiteRobot, RobosuiteRobotConfig

__all__ = ["EpisodicRobot", "RobosuiteRobot", "RobosuiteRobotConfig"]
