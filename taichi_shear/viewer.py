"""``taichi-shear view RUN_DIR|SWEEP_DIR``: a local web page that watches a run or a sweep.

The server is the Python standard library's ``http.server`` (a ThreadingHTTPServer): nothing to
install, and all it does is hand out a page and JSON read from the folder.  The page
(``viewer_page.PAGE``, no JavaScript framework) polls the JSON every two seconds and draws on
canvases: the latest frame (``latest.png`` of a ``--live`` run, else ``profile.png``), T(t) on
log-log axes, the wall p, s and s/p against time, the profiles nu, u, T and u' with error bars and
the EKT solution for the run's e, psi, H and measured mean volume fraction (Eq. 26 walls), the
trapped counts, progress, steps/s and ETA.  For a sweep folder (``index.json``), a table of the
cases with their state and main numbers, each linking to its run's page.

Safety: it binds 127.0.0.1 unless ``--host`` says otherwise (and warns when it does); it serves
only files under the folder it was given (a path is decoded, normalised and resolved, links
included, and refused unless it stays inside); it answers GET and HEAD only and never writes.
A run writes every file it reads atomically (a rename), so reading never disturbs it and never
sees half a file.

JSON endpoints: ``/api/info`` (what the folder is), ``/api/run?case=NAME`` (one run: its
live.json, or its final files once it has ended, plus ``ekt``), ``/api/sweep`` (the index with
each case's live state).  Files: ``/files/<path inside the folder>``.
"""

from __future__ import annotations

import argparse
import os
import posixpath
import sys
import threading
import urllib.parse
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from ekt.files import json_text

from .folder import RunFolder, read_json
from .io import StateFileError
from .status import LIVE, decimated_series, json_list, profile_lists

FILE_TYPES = {".png": "image/png", ".json": "application/json", ".csv": "text/csv",
              ".txt": "text/plain", ".log": "text/plain", ".mp4": "video/mp4"}
"""What /files/ serves (by extension); anything else is refused."""
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def safe_path(root: str, rel: str) -> str | None:
    """The real path of ``rel`` (URL-encoded, '/'-separated) inside ``root``, or None if it
    would leave it (``..``, an absolute path, a link pointing out) or holds a NUL."""
    rel = urllib.parse.unquote(rel)
    if "\0" in rel or rel.startswith("/") or "\\" in rel:
        return None
    norm = posixpath.normpath(rel)
    if norm.startswith("..") or posixpath.isabs(norm):
        return None
    base = os.path.realpath(root)
    target = os.path.realpath(os.path.join(base, norm))
    if target != base and os.path.commonpath([base, target]) != base:
        return None
    return target


def folder_kind(root: str) -> str:
    """"sweep" (index.json or sweep.lock there), "run" or "empty"."""
    if any(os.path.exists(os.path.join(root, f)) for f in ("index.json", "sweep.lock")):
        return "sweep"
    if any(os.path.exists(os.path.join(root, f)) for f in (LIVE, "summary.json",
                                                           "checkpoint.npz")):
        return "run"
    return "empty"


def _table(read, problems: list):
    """``read()`` (a RunFolder reader), or None with the reason added to ``problems`` where its
    file is unreadable (truncated, foreign, shapes that do not fit)."""
    try:
        return read()
    except (StateFileError, OSError, ValueError, KeyError, TypeError, IndexError) as exc:
        problems.append(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        return None


def _each(table, shape):
    """``shape(table)`` for the page, or None where the run has no such table."""
    return shape(table) if table else None


def _dict(value) -> dict:
    """``value`` if it is a JSON object, else {} (a malformed live.json or summary)."""
    return value if isinstance(value, dict) else {}


def run_report(folder: str, ekt_cache: dict | None = None) -> dict:
    """What the page shows of one run folder: state, progress, series, profile, EKT, frame;
    ``problems`` lists the files that could not be read (the rest is shown)."""
    run = RunFolder(folder)
    live, summary = _dict(run.live), (_dict(run.summary) if run.summary is not None else None)
    for key in ("params", "series", "profile"):
        if key in live and not isinstance(live[key], dict):
            live[key] = None
    problems: list[str] = []
    ended = summary is not None and live.get("state") in (None, "done")
    rep = {"state": live.get("state") or ("done" if summary else "unknown"),
           "step": live.get("step"), "target": live.get("target"), "time": live.get("time"),
           "steps_per_s": live.get("steps_per_s"), "eta_s": live.get("eta_s"),
           "T": live.get("T"), "updated": live.get("updated"),
           "params": live.get("params") or {}, "series": live.get("series"),
           "profile": live.get("profile")}
    if ended:
        p = _dict(summary.get("params"))
        sc = _dict(summary.get("scene"))
        rep.update(state="done", step=summary.get("step"), time=summary.get("time"),
                   target=summary.get("step"), eta_s=0,
                   steps_per_s=_dict(summary.get("timings")).get("steps_per_s"))
        rep["params"] = {"kind": sc.get("name"), "e": _dict(p.get("contact")).get("e"),
                         "e_wall": _dict(summary.get("contact")).get("e_wall"),
                         "psi": sc.get("psi"), "H": sc.get("H"), "n": sc.get("n_flow"),
                         "nu": sc.get("phi")}
        series = _table(lambda: _each(run.series(), decimated_series), problems)
        if series:
            rep["series"] = series
        rep["profile"] = _table(lambda: _each(run.profile(), profile_lists), problems)
    frame = "latest.png" if os.path.exists(os.path.join(folder, "latest.png")) else \
        "profile.png" if os.path.exists(os.path.join(folder, "profile.png")) else None
    rep["frame"] = frame
    rep["frame_mtime"] = os.path.getmtime(os.path.join(folder, frame)) if frame else None
    rep["ekt"] = _ekt_overlay(rep, ekt_cache if ekt_cache is not None else {})
    rep["problems"] = problems
    return rep


def _ekt_overlay(rep: dict, cache: dict) -> dict | None:
    """The EKT profiles (corrected walls, Eq. 26) for the run's e, psi, H and measured mean
    volume fraction; cached per case to 3 decimals of the volume fraction."""
    prof, par = _dict(rep.get("profile")), _dict(rep.get("params"))
    numbers = {k: par.get(k) for k in ("e", "psi", "H", "nu")}
    if any(v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)))
           for v in numbers.values()):
        return {"message": "the run's parameters are not numbers: no EKT curve"}
    e = numbers["e"]
    if e is not None and not 0.0 < e < 1.0:
        return {"message": f"EKT's steady solutions need 0 < e < 1; this run has e = {e:g}"}
    if par.get("kind") == "simple_shear" and e and numbers["nu"]:
        from ekt.simple_shear import simple_shear  # homogeneous: EKT's ratios, no profile

        try:
            return {"s_over_p": float(simple_shear(numbers["nu"], e)["s_over_p"])}
        except (ValueError, ArithmeticError) as exc:
            return {"message": f"no EKT ratio: {exc}"}
    nu = [v for v in (prof.get("nu") or []) if isinstance(v, (int, float))]
    if not nu or None in (e, numbers["psi"], numbers["H"]):
        return None
    key = (e, round(numbers["psi"], 6), numbers["H"], round(float(np.mean(nu)), 3))
    if key not in cache:
        from ekt import solve

        try:
            r = solve(key[0], key[1], key[3], key[2], bc="corrected")
        except (ValueError, ArithmeticError) as exc:  # a case outside EKT's ranges
            cache[key] = {"message": f"no EKT solution: {exc}"}
        else:
            cache[key] = ({"y": json_list(r.y), "nu": json_list(r.nu), "u": json_list(r.u),
                           "T": json_list(r.T), "du": json_list(np.gradient(r.u, r.y)),
                           "s_over_p": r.s_over_p, "message": r.message} if r.success
                          else {"message": r.message})
    return cache[key]


def sweep_report(root: str) -> dict:
    """The sweep's index rows, each with its case's live state and progress."""
    rows = read_json(os.path.join(root, "index.json"))
    rows = rows if isinstance(rows, list) else []
    out = []
    for row in (r for r in rows if isinstance(r, dict)):
        name = str(row.get("name"))
        folder = safe_path(root, name)
        live = _dict(read_json(os.path.join(folder, LIVE))) if folder else None
        item = {k: row.get(k) for k in ("name", "state", "attempts", "step", "T", "p_bottom",
                                        "s_bottom", "wall_s", "slip_bottom", "reason")}
        if live and live.get("state") == "running":
            item.update(state="running", step=live.get("step"), target=live.get("target"),
                        eta_s=live.get("eta_s"), steps_per_s=live.get("steps_per_s"))
        out.append(item)
    return {"cases": out}


IDLE_TIMEOUT_S = 20.0
"""Seconds a connection may stay silent before the server closes it (each holds a thread)."""
CHUNK_BYTES = 1 << 16
"""Bytes read and sent at a time when a file is served: a download's memory is bounded."""


class Handler(BaseHTTPRequestHandler):
    """GET/HEAD only; ``root``, the allowed Host names and the EKT cache are set on the server."""

    server_version = "taichi-shear-view"
    timeout = IDLE_TIMEOUT_S  # socket timeout: an idle connection is closed

    def log_message(self, fmt, *args):  # quiet: the terminal shows the address only
        pass

    def do_HEAD(self):
        self.do_GET(head=True)

    def do_GET(self, head: bool = False):
        if not self._host_allowed():
            return self._error(HTTPStatus.MISDIRECTED_REQUEST,
                               "this server answers requests for its own address only", head)
        try:
            self._answer(head)
        except ConnectionError:
            raise  # the client left: the server's handle_error says so in one line
        except Exception as exc:  # noqa: BLE001 - one bad file must not leave an empty reply
            note(f"error answering {self.path!r}: {type(exc).__name__}: {exc}")
            if not self._headers_sent:
                self._error(HTTPStatus.INTERNAL_SERVER_ERROR,
                            f"{type(exc).__name__}: {exc}", head)

    def _host_allowed(self) -> bool:
        """Whether the Host header names this server (a DNS-rebinding page names another)."""
        allowed = self.server.allowed_hosts
        if allowed is None:
            return True
        host = self.headers.get("Host")
        if not host:
            return False
        name = urllib.parse.urlsplit("//" + host).hostname
        return name is not None and name.lower() in allowed

    _headers_sent = False

    def end_headers(self):
        self._headers_sent = True
        super().end_headers()

    def _answer(self, head: bool) -> None:
        url = urllib.parse.urlsplit(self.path)
        query = urllib.parse.parse_qs(url.query)
        root = self.server.root
        if url.path in ("/", "/index.html"):
            from .viewer_page import PAGE

            return self._send(PAGE.encode(), "text/html; charset=utf-8", head)
        if url.path == "/api/info":
            return self._json({"kind": folder_kind(root), "name": os.path.basename(root)}, head)
        if url.path == "/api/sweep":
            return self._json(sweep_report(root), head)
        if url.path == "/api/run":
            case = query.get("case", [""])[0]
            folder = safe_path(root, case) if case else os.path.realpath(root)
            if folder is None or not os.path.isdir(folder):
                return self._error(HTTPStatus.NOT_FOUND, "no such run in this folder", head)
            with self.server.lock:
                rep = run_report(folder, self.server.ekt_cache)
            rep["case"] = case
            return self._json(rep, head)
        if url.path.startswith("/files/"):
            target = safe_path(root, url.path[len("/files/"):])
            if target is None:
                return self._error(HTTPStatus.FORBIDDEN, "outside the folder", head)
            ctype = FILE_TYPES.get(os.path.splitext(target)[1].lower())
            if ctype is None or not os.path.isfile(target):
                return self._error(HTTPStatus.NOT_FOUND, "no such file", head)
            return self._send_file(target, ctype, head)
        return self._error(HTTPStatus.NOT_FOUND, "no such page", head)

    def _refuse(self):
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "read-only", False)

    do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

    def _json(self, doc, head):
        self._send(json_text(doc).encode(), "application/json", head)

    def _headers(self, status, ctype: str, length: int) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(length))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()

    def _send(self, body: bytes, ctype: str, head: bool, status=HTTPStatus.OK):
        self._headers(status, ctype, len(body))
        if not head:
            self.wfile.write(body)

    def _send_file(self, path: str, ctype: str, head: bool) -> None:
        """Stream a file CHUNK_BYTES at a time (its size taken from the open file)."""
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            self._headers(HTTPStatus.OK, ctype, size)
            if head:
                return
            left = size
            while left > 0:
                chunk = fh.read(min(CHUNK_BYTES, left))
                if not chunk:
                    break  # the file shrank (replaced files are renamed, never truncated)
                self.wfile.write(chunk)
                left -= len(chunk)

    def _error(self, status, text, head: bool):
        self._send(json_text({"error": text}).encode(), "application/json", head, status)


def note(text: str) -> None:
    """One line on the server's terminal."""
    print(f"taichi-shear view: {text}", file=sys.stderr, flush=True)


class Server(ThreadingHTTPServer):
    """The viewer's server: a client that disconnects early is one line on the terminal, not
    a traceback."""

    daemon_threads = True

    def handle_error(self, request, client_address):
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            note(f"{client_address[0]} left before its reply was sent ({type(exc).__name__})")
        else:
            note(f"error serving {client_address[0]}: {type(exc).__name__}: {exc}")


def allowed_host_names(host: str) -> frozenset | None:
    """The Host header names a server bound to ``host`` answers: its own address and, on the
    loopback, localhost's names; None (any) for a server bound to every address."""
    if host in ("", "0.0.0.0", "::"):
        return None
    names = {host.lower().strip("[]")}
    if host in LOOPBACK:
        names |= {"localhost", "127.0.0.1", "::1"}
    return frozenset(names)


def make_server(root: str, host: str = "127.0.0.1", port: int = 8050) -> ThreadingHTTPServer:
    """A server of ``root`` (not yet serving: call serve_forever, in a thread if need be)."""
    if not os.path.isdir(root):
        raise FileNotFoundError(f"{root!r} is not a folder")
    srv = Server((host, port), Handler)
    srv.allowed_hosts = allowed_host_names(host)
    srv.root = os.path.realpath(root)
    srv.ekt_cache = {}
    srv.lock = threading.Lock()
    return srv


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="taichi-shear view", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", help="a run's output folder or a sweep's results folder")
    ap.add_argument("--port", type=int, default=8050, help="port (0: any free one)")
    ap.add_argument("--host", default="127.0.0.1",
                    help="address to bind (default 127.0.0.1: this machine only)")
    args = ap.parse_args(argv)
    if not 0 <= args.port <= 65535:
        print(f"taichi-shear view: error: --port {args.port} is outside [0, 65535]",
              file=sys.stderr)
        return 2
    if args.host not in LOOPBACK:
        print(f"taichi-shear view: warning: binding {args.host}: anyone who can reach this "
              f"machine can read {args.folder} (read-only)", file=sys.stderr)
    try:
        srv = make_server(args.folder, args.host, args.port)
    except (FileNotFoundError, OSError) as exc:
        print(f"taichi-shear view: error: {exc}", file=sys.stderr)
        return 2
    host, port = srv.server_address[:2]
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    print(f"watching {srv.root} ({folder_kind(srv.root)}): open http://{shown}:{port}/ "
          f"(Ctrl-C to stop)", flush=True)
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.server_close()
    return 0
