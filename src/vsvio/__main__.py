"""``python -m vsvio`` (also what ``torchrun -m vsvio train …`` runs)."""

import sys

from vsvio.cli import main

sys.exit(main())
