"""`roller-racer reproduce` as a script of this checkout: the code is roller_racer.lab.reproduce.

python training/reproduce.py --help
"""

import sys

from roller_racer.lab.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["reproduce", *sys.argv[1:]]))
