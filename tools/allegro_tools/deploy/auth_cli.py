"""`allegro-auth`: shared keys for network mode - keygen and check (the key-file rules and the
signer live in allegro_protocol.auth)."""

from __future__ import annotations

import argparse
import secrets
import sys
from pathlib import Path

from allegro_protocol.auth import MIN_KEY_BYTES, KeyFileError, format_key_line, load_key_file


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="allegro-auth",
        description="Shared keys for signed setpoints and commands (network mode). The firmware reads "
        "the key file named by auth.key_file in its config; every sender holds the line of its "
        "own key id. Keys never travel over LCM.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("keygen", help="print a new key-file line (32 random bytes from the OS CSPRNG)")
    gen.add_argument("--key-id", type=int, default=1, help="id of the new key; a new id per sender "
                     "lets one sender's key be revoked without touching the others (default 1)")
    chk = sub.add_parser("check", help="validate a key file (format, lengths, duplicate ids, permissions)")
    chk.add_argument("key_file", type=Path)
    args = parser.parse_args(argv)

    if args.command == "keygen":
        try:
            print(format_key_line(args.key_id, secrets.token_bytes(MIN_KEY_BYTES)))
        except ValueError as exc:
            print(f"allegro-auth: {exc}", file=sys.stderr)
            return 2
        return 0
    try:
        keys = load_key_file(args.key_file)
    except (OSError, KeyFileError) as exc:
        print(f"allegro-auth: {exc}", file=sys.stderr)
        return 1
    print(f"{args.key_file}: {len(keys)} key(s), ids {', '.join(str(k) for k in sorted(keys))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
