"""``python -m dersim ...``: the ``dersim`` command."""

import sys

from dersim.cli import main

sys.exit(main())
