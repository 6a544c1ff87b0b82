"""A real Eclipse Mosquitto broker for the MQTT tests: TLS (own CA made with openssl), a password file made
with mosquitto_passwd, persistence (so a restart keeps subscribers' sessions), on free 127.0.0.1 ports."""

from __future__ import annotations

import getpass
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

from tests.conftest import free_port, require_tool

USER = "gateway"
PASSWORD = "s3cret-plant"


def make_certs(directory: Path) -> dict[str, Path]:
    """A CA and a server certificate for 127.0.0.1/localhost (openssl, a few hundred ms)."""
    openssl = require_tool("openssl")
    d = directory
    ca_key, ca, key, csr, crt = d / "ca.key", d / "ca.crt", d / "server.key", d / "server.csr", d / "server.crt"
    run = lambda *a: subprocess.run([openssl, *a], check=True, capture_output=True)  # noqa: E731
    run("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-days", "2",
        "-subj", "/CN=test CA", "-keyout", str(ca_key), "-out", str(ca))
    run("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-subj", "/CN=localhost",
        "-keyout", str(key), "-out", str(csr))
    ext = d / "san.ext"
    ext.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key), "-CAcreateserial", "-days", "2",
        "-extfile", str(ext), "-out", str(crt))
    return {"ca": ca, "cert": crt, "key": key}


class Broker:
    """mosquitto -c <conf>: plain port (password required) and TLS port; start/stop/restart."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        self.dir.mkdir(parents=True, exist_ok=True)
        self.exe = shutil.which("mosquitto") or ("/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists()
                                                 else require_tool("mosquitto"))
        passwd_tool = require_tool("mosquitto_passwd")
        self.port = free_port()
        self.tls_port = free_port()
        self.certs = make_certs(self.dir)
        self.passwd = self.dir / "passwd"
        subprocess.run([passwd_tool, "-c", "-b", str(self.passwd), USER, PASSWORD], check=True, capture_output=True)
        (self.dir / "data").mkdir(exist_ok=True)
        self.conf = self.dir / "mosquitto.conf"
        self.conf.write_text(
            "per_listener_settings false\n"
            + (f"user {getpass.getuser()}\n" if os.geteuid() == 0 else "")  # stay root: reads the tmp files
            + "allow_anonymous false\n"
            f"password_file {self.passwd}\n"
            "persistence true\n"
            f"persistence_location {self.dir / 'data'}/\n"
            "autosave_interval 1\n"
            "max_queued_messages 100000\n"
            "log_dest stderr\n"
            "log_type error\nlog_type warning\n"
            f"listener {self.port} 127.0.0.1\n"
            f"listener {self.tls_port} 127.0.0.1\n"
            f"cafile {self.certs['ca']}\n"
            f"certfile {self.certs['cert']}\n"
            f"keyfile {self.certs['key']}\n")
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        self.proc = subprocess.Popen([self.exe, "-c", str(self.conf)], stdout=subprocess.DEVNULL,
                                     stderr=open(self.dir / "mosquitto.log", "ab"))  # noqa: SIM115
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"mosquitto exited: {(self.dir / 'mosquitto.log').read_text()[-2000:]}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.2):
                    with socket.create_connection(("127.0.0.1", self.tls_port), timeout=0.2):
                        return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not open its ports")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)  # saves the persistence file
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None

    def restart(self) -> None:
        self.stop()
        self.start()
