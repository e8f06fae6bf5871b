import sys

from sandreg.cli.main import main

sys.exit(main())
