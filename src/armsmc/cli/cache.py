"""``armsmc cache``: what the cache folder holds, and clearing it."""

from __future__ import annotations

import argparse

from .common import EXIT_OK, UsageError, emit_json


def register_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "cache",
        help="show or clear the cache of derivations and compiled libraries",
        description="The cache folder ($ARMSMC_CACHE, default $XDG_CACHE_HOME/armsmc or "
        "~/.cache/armsmc) holds SymPy derivations and compiled libraries; it is capped at "
        "$ARMSMC_CACHE_MAX_MB MiB (default 1024), least recently used entries removed first. "
        "Everything in it is rebuilt on demand.",
    )
    what = p.add_mutually_exclusive_group()
    what.add_argument(
        "--info", action="store_true", help="show the folder, its size and entries (default)"
    )
    what.add_argument("--clear", action="store_true", help="remove every entry")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_cache)


def _mib(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"


def _cmd_cache(args: argparse.Namespace) -> int:
    from .. import cache

    try:
        before = cache.info()
    except OSError as exc:
        raise UsageError(f"cache: {exc}") from None
    if args.clear:
        removed = cache.clear(before["folder"])
        after = cache.info(before["folder"])
        freed = before["bytes"] - after["bytes"]
        if args.json:
            emit_json({"cleared": len(removed), "bytes_freed": freed, **after})
            return EXIT_OK
        print(f"removed {len(removed)} files ({_mib(freed)}) from {before['folder']}")
        return EXIT_OK
    if args.json:
        emit_json(before)
        return EXIT_OK
    state = "" if before["exists"] else " (not created yet)"
    print(f"cache folder {before['folder']}{state}")
    print(f"  {before['entries']} entries, {_mib(before['bytes'])} of a cap of "
          f"{_mib(before['cap_bytes'])} ($ARMSMC_CACHE_MAX_MB); one derivation at most "
          f"{_mib(before['max_entry_bytes'])}")  # fmt: skip
    for kind, d in before["kinds"].items():
        print(f"  {kind}: {d['entries']} entries, {_mib(d['bytes'])}")
    return EXIT_OK
