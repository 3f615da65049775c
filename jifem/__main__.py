import sys

from jifem.cli import main

sys.exit(main())
