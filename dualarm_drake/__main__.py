import sys

from dualarm_drake.cli import main

sys.exit(main())
