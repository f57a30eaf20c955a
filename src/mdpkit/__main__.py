"""``python -m mdpkit``: the ``mdpkit`` command, for environments without the console script.

Examples
--------
.. code-block:: console

    $ python -m mdpkit solve deterministic --json
"""

from __future__ import annotations

import sys

from mdpkit.cli import main

if __name__ == "__main__":
    sys.exit(main())
