"""Hydra app and configs: ``caher-train`` trains one run from one fully resolved config."""
