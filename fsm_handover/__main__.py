"""``python -m fsm_handover`` runs the command line."""

import sys

from fsm_handover.cli import main

sys.exit(main())
