"""The `planner` ROS 2 executable (filled by issue 5)."""

from __future__ import annotations

import sys


def main(args: list[str] | None = None) -> int:
    print("planner: not implemented in this build yet (tracked as issue 5)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
