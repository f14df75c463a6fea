import sys

from thumbopt.cli import main

sys.exit(main())
