"""`python -m runner.nightly` (`make nightly`)."""

import sys

from runner.nightly.command import main

sys.exit(main())
