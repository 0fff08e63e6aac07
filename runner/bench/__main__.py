"""`python -m runner.bench [--quick]` (`make bench`)."""

import sys

from runner.bench.run import main

sys.exit(main())
