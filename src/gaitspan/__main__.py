"""``python -m gaitspan`` (and ``torchrun ... -m gaitspan``) runs the ``gaitspan`` command."""

import sys

from gaitspan.cli import main

sys.exit(main())
