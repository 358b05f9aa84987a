"""Scripted expert demonstrations: experts, the dataset format and the ``caher-demos`` CLI."""

from caher.demos.dataset import (
    FORMAT_VERSION,
    STANDARD_COUNTS,
    DemoDataError,
    dataset_hash,
    ensure_standard,
    generate,
    load,
    read_metadata,
    save,
    standard_path,
    subset,
)
from caher.demos.experts import PRESETS, Expert, ExpertParams, make_expert, preset

__all__ = [
    "FORMAT_VERSION",
    "PRESETS",
    "STANDARD_COUNTS",
    "DemoDataError",
    "Expert",
    "ExpertParams",
    "dataset_hash",
    "ensure_standard",
    "generate",
    "load",
    "make_expert",
    "preset",
    "read_metadata",
    "save",
    "standard_path",
    "subset",
]
