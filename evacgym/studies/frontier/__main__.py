"""``python -m evacgym.studies.frontier``: the ``evacgym frontier`` command."""

import sys

from .cli import main

sys.exit(main())
