"""``python -m delta_core.cli``: the same as the ``delta-core`` console script."""
import sys

from . import main

sys.exit(main())
