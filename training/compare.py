"""`roller-racer compare` as a script of this checkout: the code is roller_racer.lab.compare.

python training/compare.py --help
"""

import sys

from roller_racer.lab.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["compare", *sys.argv[1:]]))
