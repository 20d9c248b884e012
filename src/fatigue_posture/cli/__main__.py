"""``python -m fatigue_posture.cli``: the command line."""

from . import main

raise SystemExit(main())
