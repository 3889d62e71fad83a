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
import json
import math
import os
import posixpath
import sys
import threading
import urllib.parse
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from .folder import RunFolder, read_json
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


def run_report(folder: str, ekt_cache: dict | None = None) -> dict:
    """What the page shows of one run folder: state, progress, series, profile, EKT, frame."""
    run = RunFolder(folder)
    live, summary = run.live or {}, run.summary
    ended = summary is not None and live.get("state") in (None, "done")
    rep = {"state": live.get("state") or ("done" if summary else "unknown"),
           "step": live.get("step"), "target": live.get("target"), "time": live.get("time"),
           "steps_per_s": live.get("steps_per_s"), "eta_s": live.get("eta_s"),
           "T": live.get("T"), "updated": live.get("updated"),
           "params": live.get("params") or {}, "series": live.get("series"),
           "profile": live.get("profile")}
    if ended:
        p = summary.get("params", {})
        sc = summary.get("scene", {})
        rep.update(state="done", step=summary.get("step"), time=summary.get("time"),
                   target=summary.get("step"), eta_s=0,
                   steps_per_s=summary.get("timings", {}).get("steps_per_s"))
        rep["params"] = {"kind": sc.get("name"), "e": p.get("contact", {}).get("e"),
                         "e_wall": summary.get("contact", {}).get("e_wall"),
                         "psi": sc.get("psi"), "H": sc.get("H"), "n": sc.get("n_flow"),
                         "nu": sc.get("phi")}
        series = run.series()
        if series:
            rep["series"] = decimated_series(series)
        prof = run.profile()
        rep["profile"] = profile_lists(prof) if prof else None
    frame = "latest.png" if os.path.exists(os.path.join(folder, "latest.png")) else \
        "profile.png" if os.path.exists(os.path.join(folder, "profile.png")) else None
    rep["frame"] = frame
    rep["frame_mtime"] = os.path.getmtime(os.path.join(folder, frame)) if frame else None
    rep["ekt"] = _ekt_overlay(rep, ekt_cache if ekt_cache is not None else {})
    return rep


def _ekt_overlay(rep: dict, cache: dict) -> dict | None:
    """The EKT profiles (corrected walls, Eq. 26) for the run's e, psi, H and measured mean
    volume fraction; cached per case to 3 decimals of the volume fraction."""
    prof, par = rep.get("profile"), rep.get("params") or {}
    if par.get("kind") == "simple_shear" and par.get("e") and par.get("nu"):
        from ekt.simple_shear import simple_shear  # homogeneous: EKT's ratios, no profile

        return {"s_over_p": float(simple_shear(par["nu"], par["e"])["s_over_p"])}
    if not prof or not prof.get("nu") or None in (par.get("e"), par.get("psi"), par.get("H")):
        return None
    nu = [v for v in prof["nu"] if v is not None]
    if not nu:
        return None
    key = (par["e"], round(par["psi"], 6), par["H"], round(float(np.mean(nu)), 3))
    if key not in cache:
        from ekt import solve

        r = solve(key[0], key[1], key[3], key[2], bc="corrected")
        cache[key] = ({"y": json_list(r.y), "nu": json_list(r.nu), "u": json_list(r.u),
                       "T": json_list(r.T), "du": json_list(np.gradient(r.u, r.y)),
                       "s_over_p": r.s_over_p, "message": r.message} if r.success
                      else {"message": r.message})
    return cache[key]


def sweep_report(root: str) -> dict:
    """The sweep's index rows, each with its case's live state and progress."""
    rows = read_json(os.path.join(root, "index.json")) or []
    out = []
    for row in rows:
        name = str(row.get("name"))
        folder = safe_path(root, name)
        live = read_json(os.path.join(folder, LIVE)) if folder else None
        item = {k: row.get(k) for k in ("name", "state", "attempts", "step", "T", "p_bottom",
                                        "s_bottom", "wall_s", "slip_bottom", "reason")}
        if live and live.get("state") == "running":
            item.update(state="running", step=live.get("step"), target=live.get("target"),
                        eta_s=live.get("eta_s"), steps_per_s=live.get("steps_per_s"))
        out.append(item)
    return {"cases": out}


class Handler(BaseHTTPRequestHandler):
    """GET/HEAD only; ``root`` and the EKT cache are set on the server."""

    server_version = "taichi-shear-view"

    def log_message(self, fmt, *args):  # quiet: the terminal shows the address only
        pass

    def do_HEAD(self):
        self.do_GET(head=True)

    def do_GET(self, head: bool = False):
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
                return self._error(HTTPStatus.NOT_FOUND, "no such run in this folder")
            with self.server.lock:
                rep = run_report(folder, self.server.ekt_cache)
            rep["case"] = case
            return self._json(rep, head)
        if url.path.startswith("/files/"):
            target = safe_path(root, url.path[len("/files/"):])
            if target is None:
                return self._error(HTTPStatus.FORBIDDEN, "outside the folder")
            ctype = FILE_TYPES.get(os.path.splitext(target)[1].lower())
            if ctype is None or not os.path.isfile(target):
                return self._error(HTTPStatus.NOT_FOUND, "no such file")
            with open(target, "rb") as fh:
                return self._send(fh.read(), ctype, head)
        return self._error(HTTPStatus.NOT_FOUND, "no such page")

    def _refuse(self):
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "read-only")

    do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

    def _json(self, doc, head):
        self._send(json.dumps(doc, allow_nan=False, default=_default).encode(),
                   "application/json", head)

    def _send(self, body: bytes, ctype: str, head: bool, status=HTTPStatus.OK):
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _error(self, status, text):
        self._send(json.dumps({"error": text}).encode(), "application/json", False, status)


def _default(obj):
    if isinstance(obj, (np.floating, np.integer)):
        v = obj.item()
        return v if not isinstance(v, float) or math.isfinite(v) else None
    raise TypeError(type(obj))


def make_server(root: str, host: str = "127.0.0.1", port: int = 8050) -> ThreadingHTTPServer:
    """A server of ``root`` (not yet serving: call serve_forever, in a thread if need be)."""
    if not os.path.isdir(root):
        raise FileNotFoundError(f"{root!r} is not a folder")
    srv = ThreadingHTTPServer((host, port), Handler)
    srv.daemon_threads = True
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
