"""`python -m opspace_lab` is `opspace-lab`."""

from .cli import main

raise SystemExit(main())
