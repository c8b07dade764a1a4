"""`roller-racer train` as a script of this checkout: the code is roller_racer.lab.train.

python training/train.py --help
"""

import sys

from roller_racer.lab.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["train", *sys.argv[1:]]))
