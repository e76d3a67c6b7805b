"""``python -m agents.monitor``: the flags of ``swarm monitor`` plus ``--result-file``."""

import sys

from agents.monitor.run import main

if __name__ == "__main__":
    sys.exit(main())
