"""`roller-racer reproduce` as a script of this checkout: the code is roller_racer.reproduce.

python training/reproduce.py --help
"""

from roller_racer.reproduce import main

if __name__ == "__main__":
    main()
