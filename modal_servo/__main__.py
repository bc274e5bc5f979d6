"""python -m modal_servo: the `modal-servo` command line."""

import sys

from .cli import main

sys.exit(main())
