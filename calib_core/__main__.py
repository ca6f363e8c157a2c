import sys

from calib_core.cli.main import main

sys.exit(main())
