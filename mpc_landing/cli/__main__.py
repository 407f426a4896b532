"""`python -m mpc_landing.cli`: the `mpc-landing` command."""

import sys

from mpc_landing.cli.main import main

sys.exit(main())
