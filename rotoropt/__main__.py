import sys

from rotoropt.cli import main

sys.exit(main())
