"""`python -m cac_explain`: the `cac-explain` command line."""

import sys

from cac_explain.cli import main

sys.exit(main())
