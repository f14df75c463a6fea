import sys

from thumbopt.cli import program

sys.exit(program())
