"""cac-explain: train Causal Actor-Critic agents and see why they explore the way they do."""

__version__ = "0.1.0"
