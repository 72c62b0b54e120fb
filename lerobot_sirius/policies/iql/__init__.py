"""Implicit Q-Learning on Sirius's labels (the paper's offline-RL baseline)."""

from lerobot_sirius.policies.iql.configuration_iql import IQLConfig

__all__ = ["IQLConfig"]
