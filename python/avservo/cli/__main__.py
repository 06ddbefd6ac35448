"""``python -m avservo.cli``: the ``avservo`` command line."""
import sys

from avservo.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
