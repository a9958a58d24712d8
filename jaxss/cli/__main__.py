"""``python -m jaxss.cli``: the `jaxss` command line."""

import sys

from jaxss.cli import main

sys.exit(main())
