"""Allow ``python -m neurodyn_nav``."""

import sys

from neurodyn_nav.cli import main

sys.exit(main())
