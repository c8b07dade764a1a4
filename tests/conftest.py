import sys
from pathlib import Path

# the test helpers (numpy_oracle) live beside the tests
sys.path.insert(0, str(Path(__file__).parent))
