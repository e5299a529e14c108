"""`python -m explorer --domain tunnels`: the explorer's own command line (the same as `cigan explore`)."""

import sys

import tyro

from cigan.errors import CiganError
from explorer.app import main

if __name__ == "__main__":
    try:
        tyro.cli(main)
    except CiganError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
