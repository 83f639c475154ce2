"""``python -m controller.cli ...`` = ``fovcam ...``."""

import sys

from controller.cli import main

sys.exit(main())
