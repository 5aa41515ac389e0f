"""``python -m rgbw_service.sim DIR [DIR ...]``: Fig. 2 statistics of recordings."""

import sys

from rgbw_service.sim.stats import main

sys.exit(main())
