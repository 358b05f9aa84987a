"""The ``caher-sweep`` command line: ``caher-sweep decide ...`` adds seeds where they decide the claims
(experiments/decide.py), every other first word names an experiment (experiments/sweep.py). One dispatch here, so
that neither module imports the other's command."""

from __future__ import annotations

import sys


def sweep() -> None:
    if sys.argv[1:2] == ["decide"]:
        from experiments.decide import main

        main(sys.argv[2:])
    else:
        from experiments.sweep import main

        main()
