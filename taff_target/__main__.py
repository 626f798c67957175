import sys

from taff_target.server import main

sys.exit(main())
