"""caher: TD3 from demonstrations with Curious and Aggressive Hindsight Experience Replay."""

__version__ = "0.1.0"
