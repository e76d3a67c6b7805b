"""``python -m agents.agent``: the flags of ``swarm agent``."""

import sys

from agents.cli import main

if __name__ == "__main__":
    sys.exit(main(["agent", *sys.argv[1:]]))
