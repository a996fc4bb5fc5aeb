"""Robot-to-robot handover of the CSE shaft through the public API: one headless episode.

    python examples/shaft_handover_cse.py [--seed N] [--out DIR] [--set key=value ...]

The same walkthrough as ``shaft_handover_csi.py`` (read that one), on the CSE shaft's
scenario: only the YAML differs (``scene.shaft: CSE``). Exit code 0 on a successful
handover, 1 on a failed one, 2 on bad input.
"""

from __future__ import annotations

import sys
from pathlib import Path

from shaft_handover_csi import main  # the script's own folder is on sys.path

if __name__ == "__main__":
    sys.exit(main(scenario=Path(__file__).with_suffix(".yaml")))
