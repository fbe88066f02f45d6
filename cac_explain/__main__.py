import sys

from cac_explain.cli import main

sys.exit(main())
