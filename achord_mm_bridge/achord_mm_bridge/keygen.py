"""
`keygen FILE`: write a new team key (64 hex digits, mode 0600); never overwrites a file.

Every bridge and Data Reporter of a team reads the same key file (`key_file`).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from achord_common.team_key import KeyFileError, write_new_key


def main(argv: Sequence[str] | None = None) -> int:
    """Run the keygen command; exit 0 on success, 2 if the file exists or cannot be made."""
    parser = argparse.ArgumentParser(
        prog='keygen', description='Write a new random team key for key_file (mode 0600). '
        'Copy the same file to every robot and the base.')
    parser.add_argument('file', help='key file to create (must not exist)')
    args = parser.parse_args(argv)
    try:
        path = write_new_key(args.file)
    except KeyFileError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    print(f'wrote a new team key to {path} (mode 0600); set key_file: {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
