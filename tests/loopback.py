"""Servers the tests start stay on this machine's loopback addresses (issue #59): a network
namespace with only a loopback interface for a cluster of several processes, and the
listening sockets of processes, read from /proc, to check that none listens elsewhere."""

from __future__ import annotations

import contextlib
import ipaddress
import os
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

#: brings the namespace's loopback interface up (SIOCGIFFLAGS, SIOCSIFFLAGS with IFF_UP),
#: says so, and holds the namespace until it is killed
_HOLD = """
import fcntl, socket, struct, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
flags = struct.unpack("16sH", fcntl.ioctl(s, 0x8913, struct.pack("16sH", b"lo", 0)))[1]
fcntl.ioctl(s, 0x8914, struct.pack("16sH", b"lo", flags | 1))
print("up", flush=True)
time.sleep(1e9)
"""


@contextlib.contextmanager
def namespace() -> Iterator[list[str]]:
    """A network namespace whose one interface is loopback, held by a process for the
    block; yields the command prefix (``nsenter``) that runs a program in it. A program
    there cannot reach, nor be reached from, any address but this namespace's loopback: a
    server that listens on every interface listens on loopback alone. As root the
    namespace is the kernel's own; otherwise it is made inside a user namespace."""
    user = [] if os.geteuid() == 0 else ["--user", "--map-root-user"]
    holder = subprocess.Popen(
        ["unshare", "--net", *user, "--", sys.executable, "-c", _HOLD],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None
        if holder.stdout.readline().strip() != "up":
            holder.wait(timeout=30)
            err = holder.stderr.read() if holder.stderr else ""
            raise AssertionError(f"could not make a network namespace: {err.strip()}")
        enter = ["--user", "--preserve-credentials"] if user else []
        yield ["nsenter", "--target", str(holder.pid), *enter, "--net", "--"]
    finally:
        holder.kill()
        holder.wait(timeout=30)


def _hex_address(text: str) -> str:
    """An address of /proc/net/tcp{,6} (hex, in the host's byte order by 32-bit word)."""
    raw = bytes.fromhex(text)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    addr = ipaddress.ip_address(words)
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        return str(addr.ipv4_mapped)
    return str(addr)


def listening(pids: Iterable[int]) -> list[tuple[int, str, int]]:
    """The TCP sockets on which the processes ``pids`` listen: (pid, address, port), each
    read from the process's own network namespace (/proc/PID/net/tcp and tcp6) and matched
    to the process's open files by inode. A process that is gone is passed over."""
    out = []
    for pid in pids:
        try:
            inodes = set()
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                with contextlib.suppress(OSError):
                    link = os.readlink(fd)
                    if link.startswith("socket:["):
                        inodes.add(link[8:-1])
            for table in ("tcp", "tcp6"):
                for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
                    f = line.split()
                    if f[3] == "0A" and f[9] in inodes:  # 0A: LISTEN
                        host, port = f[1].rsplit(":", 1)
                        out.append((pid, _hex_address(host), int(port, 16)))
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return out


def not_loopback(addresses: Iterable[str]) -> list[str]:
    """The addresses of ``addresses`` that are not loopback (an unspecified one, 0.0.0.0 or
    ::, listens on every interface, so is not)."""
    return [a for a in addresses if not ipaddress.ip_address(a).is_loopback]


def descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (its children, theirs, ...), from /proc/*/stat."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError):
                stat = (d / "stat").read_text()
                parent[int(d.name)] = int(stat[stat.rindex(")") + 2 :].split()[1])
    out, frontier = [], [pid]
    while frontier:
        kids = [p for p, pp in parent.items() if pp in frontier]
        out += kids
        frontier = kids
    return out
