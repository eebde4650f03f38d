"""``python -m flexitraj.cli``: the ``flexitraj`` command."""
import sys

from flexitraj.cli.parser import main

sys.exit(main())
