import pathlib
import sys

# tests import their shared utilities as `from helpers import ...`
sys.path.insert(0, str(pathlib.Path(__file__).parent))
