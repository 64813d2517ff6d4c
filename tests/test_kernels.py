"""Notebook kernels that cannot race for a port (biofish_pin.jupyter_ipc).

The documentation build executes every tutorial and notebook through nbclient; on jupyter's
default tcp transport two builds at once can lose a port to each other's kernel. These tests
start two builds' worth of kernels at the same moment, in two processes, through the same
path the build takes (nbclient → jupyter_client → the provisioner that the environment
variable names), and check that each kernel ran on Unix-domain sockets with no TCP socket at
all, and that its socket folder is gone after shutdown."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

from biofish_pin.jupyter_ipc import PROVISIONER_ENV, PROVISIONER_NAME, IPCProvisioner

ROOT = Path(__file__).resolve().parents[1]

# one process's share: kernels started together by nbclient, each reporting from inside
BUILD = r"""
import asyncio, json, sys
import nbformat
from nbclient import NotebookClient

CELL = '''
import json, os, socket, psutil
from ipykernel.kernelapp import IPKernelApp
app = IPKernelApp.instance()
info = json.load(open(app.connection_file))
channels = [info[k] for k in ("shell_port", "iopub_port", "stdin_port", "control_port", "hb_port")]
conns = psutil.Process().net_connections(kind="all")
listening = {c.laddr.port for c in conns if c.family == socket.AF_INET and c.status == "LISTEN"}
unix = {c.laddr for c in conns if c.family == socket.AF_UNIX and str(c.laddr).startswith(app.ip)}
print(json.dumps({"transport": app.transport, "ip": app.ip, "pid": os.getpid(),
                  "tcp_channels": len(set(channels) & listening), "unix_channels": len(unix)}))
'''

async def one():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(CELL)])
    await NotebookClient(nb, timeout=120, startup_timeout=120).async_execute()
    return json.loads(nb.cells[0].outputs[0]["text"])

async def main(n):
    return await asyncio.gather(*(one() for _ in range(n)))

print(json.dumps(asyncio.run(main(int(sys.argv[1])))))
"""


def test_the_provisioner_is_registered_under_its_name():
    """jupyter_client finds the provisioner through the entry point the package declares."""
    (ep,) = entry_points(group="jupyter_client.kernel_provisioners", name=PROVISIONER_NAME)
    assert ep.load() is IPCProvisioner


def test_two_builds_worth_of_kernels_start_at_once_on_unix_sockets(tmp_path):
    """Two processes (two builds; a build runs one kernel at a time) start two kernels each
    at the same moment; every one runs, on its own sockets, no channel on a TCP port, and
    leaves no socket folder behind."""
    env = {**os.environ, PROVISIONER_ENV: PROVISIONER_NAME, "TMPDIR": str(tmp_path)}
    script = tmp_path / "build.py"
    script.write_text(BUILD)
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), "2"],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    reports = []
    for proc in procs:
        out, err = proc.communicate(timeout=240)
        assert proc.returncode == 0, err
        reports += json.loads(out.splitlines()[-1])
    assert len(reports) == 4
    assert {r["transport"] for r in reports} == {"ipc"}
    # the five channels on the kernel's own sockets; none on a TCP port chosen beforehand
    assert all(r["unix_channels"] == 5 and r["tcp_channels"] == 0 for r in reports), reports
    folders = {Path(r["ip"]).parent for r in reports}
    assert len(folders) == 4 and all(Path(r["ip"]).is_absolute() for r in reports)
    assert not any(f.exists() for f in folders)  # removed at shutdown
    assert len({r["pid"] for r in reports}) == 4


def test_without_the_provisioner_the_kernels_listen_on_tcp(tmp_path):
    """The check above can fail: jupyter's default start binds TCP ports."""
    env = {k: v for k, v in os.environ.items() if k != PROVISIONER_ENV}
    script = tmp_path / "build.py"
    script.write_text(BUILD)
    out = subprocess.run(
        [sys.executable, str(script), "1"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        check=True,
    ).stdout
    (report,) = json.loads(out.splitlines()[-1])
    assert report["transport"] == "tcp" and report["tcp_channels"] == 5


def test_the_docs_build_selects_the_provisioner():
    """Loading docs/conf.py (as Sphinx does, before myst-nb starts a kernel) selects it."""
    code = (
        "import os, runpy; runpy.run_path('docs/conf.py');"
        f" print(os.environ.get('{PROVISIONER_ENV}'))"
    )
    env = {k: v for k, v in os.environ.items() if k != PROVISIONER_ENV}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == PROVISIONER_NAME
