"""``python -m daemon`` is ``sliderctl``."""

import sys

from daemon.cli import main

sys.exit(main())
