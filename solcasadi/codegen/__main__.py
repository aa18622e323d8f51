"""``python -m solcasadi.codegen SYSTEM [--out DIR] [--seed S]``: the same as ``solcasadi codegen``."""

import sys

from ..cli import main

if __name__ == "__main__":
    sys.exit(main(["codegen", *sys.argv[1:]]))
