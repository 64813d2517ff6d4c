"""A meshcat ZMQ/WebSocket server bound to 127.0.0.1, with an explicit web port.

Run as ``python -m biofish_pin._meshcat_server [--port N]``; prints ``zmq_url=...``
and ``web_url=...`` like ``meshcat-server`` (whose command line cannot choose the
web port), or exits with code 3 and ``error: port N is busy``.
"""

from __future__ import annotations

import argparse
import sys


def main() -> int:
    """Start the bridge and serve until killed."""
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, default=None)
    args = p.parse_args()
    try:
        bridge = ZMQWebSocketBridge(host="127.0.0.1", port=args.port)
    except OSError as err:
        print(f"error: port {args.port} is busy ({err.strerror})", flush=True)
        return 3
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
