"""``python -m evacgym.studies.contextual``: the ``evacgym contextual`` command."""

import sys

from .cli import main

sys.exit(main())
