"""`roller-racer compare` as a script of this checkout: the code is roller_racer.compare.

python training/compare.py --help
"""

from roller_racer.compare import main

if __name__ == "__main__":
    main()
