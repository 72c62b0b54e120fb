"""Names of the features and batch entries that Sirius adds to LeRobot's.

Datasets carry ``class`` (who acted, see :mod:`lerobot_sirius.data.labels`) and ``round`` (the
deployment round, 0 for the warm-start demonstrations) in every frame, and ``next.success`` where the
task reports it. Training batches carry ``loss_weight``: one weight per timestep of each window,
which a policy multiplies into its per-timestep loss (see docs/architecture.md, "the path of a
frame's class").
"""

from __future__ import annotations

CLASS_FEATURE = "class"
ROUND_FEATURE = "round"
SUCCESS_FEATURE = "next.success"
# Leader-arm handover ramp frames (docs/hardware.md, "Handover"); only datasets recorded with a leader arm.
HANDOVER_FEATURE = "handover"
# LeRobot 0.7's ``lerobot-rollout --strategy.type=dagger``: True on the frames a person drove.
INTERVENTION_FEATURE = "intervention"
# True on the frames at which the robot asked its operator for help (``risk/help.py``).
HELP_REQUEST_FEATURE = "help_request"
LOSS_WEIGHT_KEY = "loss_weight"
# Batch key of each transition's reward from the labels, for offline-RL policies (``data/rewards.py``).
REWARD_KEY = "sirius_reward"
