"""Build the FMUs of every shipped model and controller into this directory and regenerate README.md.

    python fmus/build.py [OUT_DIR]
"""
import sys
from pathlib import Path

from hydroflex.fmi import build_shipped

if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    for path in build_shipped(out):
        print(path)
