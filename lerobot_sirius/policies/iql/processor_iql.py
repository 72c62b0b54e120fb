"""Pre- and post-processing of ``iql``: the same normalisation pipelines as ``bc_rnn``."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_sirius.policies.bc_rnn.processor_bc_rnn import make_bc_rnn_pre_post_processors
from lerobot_sirius.policies.iql.configuration_iql import IQLConfig


def make_iql_pre_post_processors(
    config: IQLConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """State by mean/std, actions by min/max to [-1, 1] (the actor's tanh-bounded means)."""
    return make_bc_rnn_pre_post_processors(config, dataset_stats)
