#!/usr/bin/env python3
"""``probe.py ENDPOINT CONFIG``: try to open a Zenoh client session to ENDPOINT with CONFIG (the
maglev processes' session settings on top).  Exit 0 when it connected, 3 when it was refused.
"""

import sys

import zenoh

from maglev_runtime.bus.zenoh_backend import session_config


def main(endpoint: str, config: str) -> int:
    try:
        session = zenoh.open(session_config("client", [endpoint], config_file=config))
    except Exception as exc:  # zenoh.ZError: the TLS handshake or the connection failed
        print(f"refused: {' '.join(str(exc).split())[:300]}")
        return 3
    session.close()
    print("connected")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
