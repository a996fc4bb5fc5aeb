"""Robot-to-robot handover of the CSI shaft: one headless episode, its summary and plots.

Run: `python examples/shaft_handover_csi.py [--seed N] [--out DIR] [--set k=v ...]`, the
same as `fsm-handover run examples/shaft_handover_csi.yaml` (exit 0 on a successful
handover, 1 on a failed one, 2 on bad input).
"""

import sys
from pathlib import Path

from fsm_handover.cli import main

if __name__ == "__main__":
    scenario = Path(__file__).with_suffix(".yaml")
    sys.exit(main(["run", str(scenario), "--out", "runs/shaft_handover_csi", *sys.argv[1:]]))
