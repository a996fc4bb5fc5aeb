"""Human-to-robot episodes of the bottle under `--set`-style overrides, one per SEED@EXTRA:
outcome, failure, why the person let go, true peak forces on the object.
Usage: python tools/hand_variants.py "controllers.hand_force_limit_Nm=0.25" \
    233227757@ 3543069911@reality.camera_center_error_px=15 \
    3644269654@reality.camera_center_error_px=40"""

import sys
from pathlib import Path

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

# the project's examples, wherever this is run from
EXAMPLES = str(Path(__file__).resolve().parents[4] / "examples")

sets = sys.argv[1].split(";") if sys.argv[1] else []
for arg in sys.argv[2:]:
    seed, extra = arg.split("@")
    sc = load_scenario(
        EXAMPLES + "/human_to_robot.yaml", ["object=bottle", *sets, *([extra] if extra else [])]
    )
    s = run_episode(sc, seed=int(seed)).summary
    print(
        sys.argv[1],
        seed,
        extra,
        s["outcome"],
        s["failure"],
        s["human_release"],
        s["true_peak_force_on_object_N"],
        flush=True,
    )
