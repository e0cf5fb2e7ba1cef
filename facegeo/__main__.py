import sys

from facegeo.cli import main

sys.exit(main())
