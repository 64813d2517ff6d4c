"""A meshcat ZMQ/WebSocket server bound to one address (loopback by default).

Run as ``python -m biofish_pin._meshcat_server [--host H] [--port N] [--parent-pid P]``;
prints ``zmq_url=...`` and ``web_url=...`` like ``meshcat-server`` (whose command
line can choose neither the web port nor the web address), or exits with code 3
and ``error: ...``.

meshcat's own bridge binds its ZMQ socket to the host it is given but lets
tornado listen on *every* interface for the web port; :class:`BoundBridge`
makes the web server listen on the same address as the ZMQ socket.  With
``--parent-pid`` the server stops by itself once that process is gone, so a
viewer killed with SIGKILL does not leave an orphan server behind.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys

#: How often the server checks that its parent is still alive [ms].
PARENT_POLL_MS = 500


def _bridge_class():
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class BoundBridge(ZMQWebSocketBridge):
        """meshcat's bridge with the web server bound to ``host`` only."""

        def make_app(self):
            app = super().make_app()
            app.listen = functools.partial(app.listen, address=self.host)
            return app

    return BoundBridge


def _parent_alive(pid: int) -> bool:
    if os.getppid() != pid:  # re-parented: the parent is gone
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def main(argv: list[str] | None = None) -> int:
    """Start the bridge and serve until killed (or until the parent process exits)."""
    p = argparse.ArgumentParser()
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=None)
    p.add_argument("--parent-pid", type=int, default=None)
    args = p.parse_args(argv)
    try:
        bridge = _bridge_class()(host=args.host, port=args.port)
    except OSError as err:
        print(f"error: port {args.port} is busy or cannot be bound ({err.strerror})", flush=True)
        return 3
    except Exception as err:  # meshcat raises a bare Exception when no port is free
        print(f"error: {err}", flush=True)
        return 3
    if args.parent_pid is not None:
        from tornado.ioloop import PeriodicCallback

        def check_parent() -> None:
            if not _parent_alive(args.parent_pid):
                bridge.ioloop.stop()

        PeriodicCallback(check_parent, PARENT_POLL_MS).start()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
