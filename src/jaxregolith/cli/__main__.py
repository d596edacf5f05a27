import sys

from jaxregolith.cli import main

sys.exit(main())
