"""``python -m agents.learners ALGO ENV_ID ...``: :func:`agents.learners.train.main`."""

import sys

from agents.learners.train import main

sys.exit(main())
