import sys

from khepera.cli import main

sys.exit(main())
