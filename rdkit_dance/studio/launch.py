"""``rdkit-dance studio``: the studio page served by Voilà, one kernel per page.

Part of :mod:`rdkit_dance.studio` (import from there). No web server of ours: `Voilà
<https://voila.readthedocs.io>`_ (Jupyter's app server for widget pages) runs a one-cell
notebook that shows :class:`.page.StudioPage`, and gives every page (every tab, every
person) its own kernel, so sessions never share state. :func:`serve`:

- makes a run folder: ``page/`` holds the notebook and nothing else (Voilà serves no other
  file: ``file_allowlist`` is empty), ``sessions/`` the sessions' upload folders, outside
  anything served;
- listens on 127.0.0.1 unless ``host`` says otherwise, always behind a random token in the
  URL it prints (on a network, that token is the only key);
- passes the settings to the kernels in one environment variable
  (:data:`CONFIG_ENV`, a JSON file of the run folder), read by :func:`page_from_config`;
- on Ctrl-C (or SIGTERM) Voilà shuts every kernel down; then the run folder is removed. If
  that has not ended :data:`STOP_GRACE_S` seconds after the signal (a kernel stuck in native
  code, a shutdown that hangs), the studio kills its kernels, removes the folder and exits
  (:func:`kill_children`), so the command always stops.

Works offline: Voilà, ipywidgets and anywidget serve their scripts from the installed packages.
"""
from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Any, Sequence

from ..errors import RdkitDanceError

__all__ = ["serve", "page_from_config", "CONFIG_ENV", "studio_url", "NOTEBOOK", "STOP_GRACE_S",
           "kill_children", "watch_stop"]

#: Environment variable naming the run's settings file (read in each page's kernel).
CONFIG_ENV = "RDKIT_DANCE_STUDIO_CONFIG"
#: The one cell of the page's notebook.
NOTEBOOK = {
    "cells": [{"cell_type": "code", "execution_count": None, "id": "studio", "metadata": {},
               "outputs": [],
               "source": ["from rdkit_dance.studio import page_from_config\n",
                          "page_from_config()"]}],
    "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python",
                                "name": "python3"},
                 "language_info": {"name": "python"}},
    "nbformat": 4, "nbformat_minor": 5}
#: Where the studio's Voilà template lives (``voila/templates/rdkit-studio``: Voilà's lab
#: template without its links to a CDN, so that the page works offline).
TEMPLATE_ROOT = Path(__file__).resolve().parent
#: Seconds a page's kernel may sit idle with no page connected before it is shut down (a
#: tab closed without Voilà hearing of it).
CULL_IDLE_S = 1800
#: Seconds Voilà gets, after Ctrl-C or SIGTERM, to shut its kernels down before the studio
#: kills them and exits (a browser test once saw Voilà's shutdown still running after 60 s).
STOP_GRACE_S = 20.0


def _loopback(host: str) -> bool:
    return host in ("127.0.0.1", "localhost", "::1")


def studio_url(host: str, port: int, token: str) -> str:
    """The address to open (a name a browser elsewhere can reach when ``host`` is 0.0.0.0)."""
    shown = socket.gethostname() if host in ("0.0.0.0", "::", "") else host
    if ":" in shown:
        shown = f"[{shown}]"
    return f"http://{shown}:{port}/?token={token}"


def _check_port(host: str, port: int) -> None:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            raise RdkitDanceError(f"--port {port}: cannot listen on {host}:{port} "
                                  f"({exc.strerror or exc}); choose another port") from None


def serve(music: str | Path | None = None, models: str | Path | None = None, port: int = 8866,
          host: str = "127.0.0.1", open_browser: bool = True,
          tracks: Sequence[str | Path] = (), max_upload_mb: float | None = None,
          token: str | None = None, log_level: str = "WARN") -> int:
    """Serve the studio until Ctrl-C; returns 0.

    Parameters
    ----------
    music : str or Path, optional
        A song to open every page with (its beats are found when a page opens).
    models : str or Path, optional
        A bundle folder (default the bundled tiny models).
    port : int
        TCP port; it must be free.
    host : str
        Address to listen on: 127.0.0.1 (default: this machine only), or 0.0.0.0 to let
        other machines in (they need the token in the printed URL).
    open_browser : bool
        Open the page in the default browser.
    tracks : sequence of paths
        More songs for the page's track list (each with an optional ``.txt`` credit file
        beside it, first line shown).
    max_upload_mb : float, optional
        Upload cap (default 200 MB).
    token : str, optional
        The URL's token (default: a new random one per run).

    Raises
    ------
    RdkitDanceError
        A port that is taken, a models folder that is not a bundle, a track that is not a
        file: before anything is served.
    """
    from ..bundle import load_bundle
    from .page import Track, bundled_tracks
    from .uploads import MUSIC_SUFFIXES

    import importlib.util
    if importlib.util.find_spec("voila") is None:
        raise RdkitDanceError("the studio runs on Voila, which is not installed: "
                              "pip install 'rdkit-dance[studio]'")
    _check_port(host, int(port))
    bundle = load_bundle(models)             # a bad folder fails here, in one line
    entries = bundled_tracks()
    start = None
    for p in ([music] if music is not None else []) + list(tracks):
        p = Path(p).resolve()
        if not p.is_file() or p.suffix.lower() not in MUSIC_SUFFIXES:
            raise RdkitDanceError(f"{p}: not a music file (wav, mp3, ogg or flac)")
        credit_file = p.with_suffix(".txt")
        if not credit_file.is_file():
            credit_file = p.with_name(p.name.split(".")[0] + ".txt")
        credit = (credit_file.read_text(errors="replace").strip().splitlines() or [""])[0] \
            if credit_file.is_file() else ""
        entries.append(Track(p.name, p, credit))
        if music is not None and start is None:
            start = len(entries) - 1
    run = Path(tempfile.mkdtemp(prefix="rdkit-dance-studio-"))
    old_path = os.environ.get("JUPYTER_PATH")
    try:
        (run / "page").mkdir()
        (run / "sessions").mkdir()
        notebook = run / "page" / "studio.ipynb"
        notebook.write_text(json.dumps(NOTEBOOK, indent=1))
        cap = None if max_upload_mb is None else int(float(max_upload_mb) * 1024 * 1024)
        config = {"models": str(bundle.path) if bundle.path else None,
                  "tracks": [t.to_dict() for t in entries], "music": start,
                  "sessions": str(run / "sessions"), "max_upload": cap}
        (run / "config.json").write_text(json.dumps(config, indent=1))
        os.environ[CONFIG_ENV] = str(run / "config.json")
        # Voilà finds templates on the Jupyter data path; ours is first.
        os.environ["JUPYTER_PATH"] = os.pathsep.join(
            [str(TEMPLATE_ROOT)] + ([old_path] if old_path else []))
        token = token or secrets.token_urlsafe(24)
        url = studio_url(host, int(port), token)
        # Chunks of uploads are 1 MiB: websocket messages stay far below tornado's limit.
        argv = [str(notebook), f"--Voila.ip={host}", f"--port={int(port)}",
                "--Voila.port_retries=0", f"--token={token}",
                "--VoilaConfiguration.template=rdkit-studio",
                f"--Voila.open_browser={bool(open_browser)}", f"--Voila.log_level={log_level}",
                "--VoilaConfiguration.show_tracebacks=False",
                f"--MappingKernelManager.cull_idle_timeout={CULL_IDLE_S}",
                "--MappingKernelManager.cull_interval=60",
                "--MappingKernelManager.cull_connected=False"]
        lines = [f"rdkit-dance studio: {url}"]
        if not _loopback(host):
            lines.append(f"  listening on {host}: anyone who can reach this machine and has "
                         "the URL (its token) can use the studio")
        lines.append("  Ctrl-C stops it")
        _run_voila(argv, "\n".join(lines), run)
        print("rdkit-dance studio: stopped", flush=True)
        return 0
    finally:
        os.environ.pop(CONFIG_ENV, None)
        if old_path is None:
            os.environ.pop("JUPYTER_PATH", None)
        else:
            os.environ["JUPYTER_PATH"] = old_path
        shutil.rmtree(run, ignore_errors=True)


def kill_children() -> int:
    """Kill (SIGKILL) every process this one started, theirs too (the page kernels); how
    many. Uses psutil (ipykernel's dependency); without it, none."""
    try:
        import psutil
    except ImportError:
        return 0
    kids = psutil.Process().children(recursive=True)
    for p in kids:
        try:
            p.kill()
        except psutil.Error:
            pass
    return len(kids)


def watch_stop(run: Path | None, grace: float) -> None:
    """After ``grace`` seconds: kill the kernels, remove the run folder, exit 0 (a daemon
    timer; a clean stop before then ends the process first)."""
    import threading

    def force() -> None:
        n = kill_children()
        if run is not None:
            shutil.rmtree(run, ignore_errors=True)
        print(f"rdkit-dance studio: stopped ({n} kernel process(es) killed: the shutdown took "
              f"over {grace:g} s)", flush=True)
        os._exit(0)
    timer = threading.Timer(grace, force)
    timer.daemon = True
    timer.start()


def _run_voila(argv: list[str], ready: str, run: Path | None = None) -> None:
    """Voilà's own application, in this process, until Ctrl-C or SIGTERM; ``ready`` is
    printed once it listens (the first thing its event loop does). The first stop signal
    also starts :func:`watch_stop` (:data:`STOP_GRACE_S`)."""
    import signal
    import tornado.ioloop
    from traitlets.config import Config
    from voila.app import Voila

    app = Voila()
    # Serve no file of the page's folder (Voilà's /voila/files/): an empty allow-list.
    # Load only the front-end extensions the page uses (ipywidgets, Voilà's widget manager,
    # anywidget): others installed beside JupyterLab (notebook, nbgrader ...) fail outside it.
    app.update_config(Config({"VoilaConfiguration": {
        "file_allowlist": [],
        "extension_allowlist": ["@jupyter-widgets/jupyterlab-manager", "anywidget",
                                "@voila-dashboards/widgets-manager8",
                                "@voila-dashboards/widgets-manager7"]}}))
    app.initialize(argv)    # installs Voilà's SIGTERM handler
    armed: list[bool] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        before = signal.getsignal(sig)

        def on_stop(signum, frame, before=before):
            if not armed:                  # the first stop signal starts the watch, once
                armed.append(True)
                watch_stop(run, STOP_GRACE_S)
            if not callable(before):
                raise KeyboardInterrupt
            before(signum, frame)          # SIGINT: KeyboardInterrupt; SIGTERM: Voilà's stop
        signal.signal(sig, on_stop)
    # Voilà listens, then starts this thread's loop: the callback runs when the port is open.
    tornado.ioloop.IOLoop.current().add_callback(lambda: print(ready, flush=True))
    try:
        app.start()          # Voilà catches KeyboardInterrupt and shuts its kernels down
    except KeyboardInterrupt:  # a second Ctrl-C during that shutdown
        pass


def page_from_config(path: str | Path | None = None) -> Any:
    """The studio page of one kernel, made from the run's settings file (:data:`CONFIG_ENV`).

    Without a settings file: the page with the bundled models and tracks.
    """
    from .page import StudioPage, Track
    path = path or os.environ.get(CONFIG_ENV)
    if not path:
        return StudioPage()
    cfg = json.loads(Path(path).read_text())
    tracks = [Track(t["name"], t["path"], t.get("credit", "")) for t in cfg["tracks"]]
    page = StudioPage(cfg.get("models"), tracks=tracks, music=cfg.get("music"),
                      folder_root=cfg.get("sessions"), max_upload=cfg.get("max_upload"))
    from IPython.display import display
    display(page.widget)
    return None
