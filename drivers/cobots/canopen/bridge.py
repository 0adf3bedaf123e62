"""A CAN bus between processes on 127.0.0.1: a small server speaking the socketcand protocol.

python-can's `socketcand` interface is the client. Every frame a client sends (`< send ... >`)
reaches every other client on the same channel as `< frame ... >`, as on a real bus (the
sender does not hear itself). Only the raw mode of socketcand is served.
Run: `python -m drivers.cobots.canopen.bridge --port 29536`.
"""

from __future__ import annotations

import argparse
import logging
import socket
import threading
import time

log = logging.getLogger(__name__)

#: the client reads the rawmode "< ok >" on its own; frames start only after this pause
HANDSHAKE_GAP_S = 0.02


class _Client:
    def __init__(self, conn: socket.socket) -> None:
        self.conn = conn
        self.channel: str | None = None
        self.raw = False
        self.lock = threading.Lock()

    def write(self, text: str) -> bool:
        try:
            with self.lock:
                self.conn.sendall(text.encode("ascii"))
            return True
        except OSError:
            return False


class Bridge:
    """The socketcand-protocol server; `start()` serves in background threads until `close()`."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError(f"the CAN bridge serves loopback only, not {host!r}")
        self.server = socket.create_server((host, port), reuse_port=False)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.host, self.port = self.server.getsockname()[:2]
        self.clients: list[_Client] = []
        self.lock = threading.Lock()
        self.frames = 0
        self._closed = threading.Event()

    def start(self) -> Bridge:
        """Accept clients in a background thread."""
        threading.Thread(target=self._accept, name="can-bridge", daemon=True).start()
        return self

    def serve_forever(self) -> None:
        """Accept clients in this thread (the bridge process)."""
        self._accept()

    def close(self) -> None:
        """Stop serving and drop every client (they see the connection close)."""
        self._closed.set()
        try:
            self.server.close()
        except OSError:
            pass
        with self.lock:
            for client in self.clients:
                _shut(client.conn)
            self.clients.clear()

    def drop(self, channel: str | None = None) -> None:
        """Cut every client (of one channel): a cable pulled out (fault tests)."""
        with self.lock:
            cut = [c for c in self.clients if channel is None or c.channel == channel]
            self.clients = [c for c in self.clients if c not in cut]
        for client in cut:
            _shut(client.conn)

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client = _Client(conn)
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: _Client) -> None:
        client.write("< hi >")
        buffer = ""
        try:
            while True:
                data = client.conn.recv(4096)
                if not data:
                    break
                buffer += data.decode("ascii", "replace")
                frames: list[str] = []  # what this read carried, to every peer in one write
                while True:
                    start, end = buffer.find("<"), buffer.find(">")
                    if start < 0 or end < 0:
                        break
                    self._command(client, buffer[start + 1:end].split(), frames)
                    buffer = buffer[end + 1:]
                if frames:
                    self._forward(client, "".join(frames))
                if len(buffer) > 4096:
                    buffer = ""
        except OSError:
            pass
        finally:
            with self.lock:
                if client in self.clients:
                    self.clients.remove(client)
            _shut(client.conn)

    def _command(self, client: _Client, words: list[str], frames: list[str]) -> None:
        if not words:
            return
        verb = words[0]
        if verb == "open" and len(words) == 2:
            client.channel = words[1]
            client.write("< ok >")
        elif verb == "rawmode" and client.channel is not None:
            client.write("< ok >")
            time.sleep(HANDSHAKE_GAP_S)  # the client reads "< ok >" alone (one recv) first
            client.raw = True
            with self.lock:
                self.clients.append(client)
        elif verb == "send" and client.raw and len(words) >= 3:
            frame = _frame(words)
            if frame:
                frames.append(frame)
        else:
            client.write(f"< error unsupported command {verb} >")

    def _forward(self, sender: _Client, frames: str) -> None:
        """The frames one client sent, to every other client on its channel (one write each)."""
        self.frames += frames.count("<")
        with self.lock:
            peers = [c for c in self.clients if c is not sender and c.channel == sender.channel]
        for peer in peers:
            peer.write(frames)


def _frame(words: list[str]) -> str:
    """`send ID LEN B0 ...` as the `< frame ID TIME DATA >` peers receive ('' when malformed)."""
    try:
        can_id = int(words[1], 16)
        length = int(words[2], 16)
        data = bytes(int(b, 16) for b in words[3:3 + length])
    except ValueError:
        return ""
    ident = f"{can_id:08X}" if len(words[1]) > 3 else f"{can_id:03X}"
    return f"< frame {ident} {time.time():.6f} {data.hex().upper()} >"


def _shut(conn: socket.socket) -> None:
    try:
        conn.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    conn.close()


def main(argv: list[str] | None = None) -> int:
    """Serve the bridge until killed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=29536)
    args = parser.parse_args(argv)
    bridge = Bridge(args.host, args.port)
    print(f"can bridge on {bridge.host}:{bridge.port}", flush=True)
    bridge.serve_forever()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
