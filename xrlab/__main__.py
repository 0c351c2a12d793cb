import sys

from xrlab.cli import main

sys.exit(main())
