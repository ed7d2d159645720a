"""``python -m evacgym.studies.compare``: the ``evacgym compare`` command."""

import sys

from .cli import main

sys.exit(main())
