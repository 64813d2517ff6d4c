"""Jupyter kernels on the ``ipc`` transport: kernel start-up that cannot race for a port.

A Jupyter kernel manager on the default ``tcp`` transport picks five free ports, closes them,
writes them into the connection file and starts the kernel, which then binds them. Between the
two, any other process on the machine may take one of those ports, and the kernel dies with
``zmq.error.ZMQError: Address already in use``: two documentation builds (or a build and a
notebook server) that start kernels at the same moment can fail each other.

:class:`IPCProvisioner` is a jupyter_client kernel provisioner (registered under the entry
point ``biofish-ipc`` of the group ``jupyter_client.kernel_provisioners``) that starts the
kernel on Unix-domain sockets in a folder of its own instead: no port is chosen, so nothing
can take it first, and the sockets are private to the user (mode 0700). Select it for every
kernel a process starts with::

    JUPYTER_DEFAULT_PROVISIONER_NAME=biofish-ipc jupyter nbconvert --execute --to notebook x.ipynb

The documentation build (``docs/conf.py``) sets that variable before myst-nb starts a kernel.
This module needs ``jupyter_client`` (the ``docs`` extra), imported only here.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from typing import Any

from jupyter_client.provisioning import LocalProvisioner

#: The provisioner's name, as registered in the ``jupyter_client.kernel_provisioners`` group.
PROVISIONER_NAME = "biofish-ipc"
#: The environment variable with which jupyter_client chooses the default provisioner.
PROVISIONER_ENV = "JUPYTER_DEFAULT_PROVISIONER_NAME"


class IPCProvisioner(LocalProvisioner):  # type: ignore[misc]
    """A local kernel whose five channels are Unix-domain sockets in a private folder.

    Before the connection file is written, the kernel manager's transport becomes ``ipc`` and
    its address a path in a new folder (``tempfile.mkdtemp``, mode 0700), absolute so that the
    kernel finds its sockets whatever its working directory. The folder is removed when the
    kernel is shut down for good (a restart keeps it, with the connection file).
    """

    socket_dir: str | None = None

    async def pre_launch(self, **kwargs: Any) -> dict[str, Any]:
        """Move the kernel manager to the ipc transport, then launch as the local provisioner."""
        km = self.parent
        if km is not None and self.socket_dir is None:
            self.socket_dir = tempfile.mkdtemp(prefix="biofish-kernel-")
            km.transport = "ipc"
            km.ip = os.path.join(self.socket_dir, "kernel")
        result: dict[str, Any] = await super().pre_launch(**kwargs)
        return result

    async def cleanup(self, restart: bool = False) -> None:
        """Clean up as the local provisioner; remove the socket folder unless restarting."""
        await super().cleanup(restart=restart)
        if not restart and self.socket_dir is not None:
            shutil.rmtree(self.socket_dir, ignore_errors=True)
            self.socket_dir = None
