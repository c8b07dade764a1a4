"""`roller-racer train` as a script of this checkout: the code is roller_racer.train.

python training/train.py --help
"""

from roller_racer.train import main

if __name__ == "__main__":
    main()
