"""Warm start plus rounds of gated deployment and learning: ``lerobot-sirius rounds``."""
