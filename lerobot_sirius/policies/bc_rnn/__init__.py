"""BC-RNN with a Gaussian-mixture action head (the Sirius paper's policy)."""

from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig

__all__ = ["BCRNNConfig"]
