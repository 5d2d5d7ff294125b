"""``granmix explore``: a local web page of the kinetic theory, with DSMC checks."""

from __future__ import annotations

import threading
import webbrowser
from pathlib import Path

import click

from granmix.cli._options import PathParam
from granmix.errors import ParameterError


def serve(host: str = "127.0.0.1", port: int = 0, *, open_browser: bool = True,
          cache_dir=None, limits=None, log_level: str = "warning", ready=None) -> None:
    """Serve the page until interrupted; print its URL first.

    ``ready`` (optional) is called with the URL once the socket listens.
    """
    import uvicorn

    from granmix.explore._jobs import Limits
    from granmix.explore._server import bind, create_app

    if not 0 <= port <= 65535:
        raise ParameterError("port", f"must be in 0..65535, got {port}")
    sock = bind(host, port)
    actual = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{actual}/"
    click.echo(f"granmix explore: {url}  (Ctrl+C to stop)", err=False)
    app = create_app(cache_dir=cache_dir, limits=limits or Limits())
    server = uvicorn.Server(uvicorn.Config(app, log_level=log_level, lifespan="off"))
    if ready is not None:
        ready(url)
    if open_browser:
        threading.Timer(0.5, webbrowser.open, args=(url,)).start()
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:  # Ctrl+C: uvicorn has shut down cleanly and re-raised it
        click.echo("granmix explore: stopped", err=True)
    finally:
        sock.close()


@click.command()
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (127.0.0.1: this machine only).")
@click.option("--port", type=int, default=0, show_default=True,
              help="Port to listen on (0: a free port, printed).")
@click.option("--no-browser", "no_browser", is_flag=True,
              help="Only print the URL, do not open a browser.")
@click.option("--cache", "cache", type=PathParam(file_okay=False), default=None,
              help="DSMC cache folder (default: $GRANMIX_CACHE or .granmix-cache, as "
                   "granmix reproduce; points go in its dsmc/).")
@click.option("--no-cache", "no_cache", is_flag=True, help="Run DSMC checks without a cache.")
@click.option("--max-particles", "max_particles", type=int, default=200_000,
              show_default=True, help="Largest DSMC check a page may ask for: particles.")
@click.option("--max-collisions", "max_collisions", type=float, default=1e8,
              show_default=True,
              help="Largest DSMC check: particles x collisions per particle.")
def explore(host, port, no_browser, cache, no_cache, max_particles, max_collisions):
    """A local web page of the theory: every parameter, a live curve, DSMC checks.

    Example (then open the printed URL):

      granmix explore --no-browser
    """
    if not 0 <= port <= 65535:
        raise ParameterError("port", f"must be in 0..65535, got {port}")
    if max_particles < 100:
        raise ParameterError(f"max-particles: must be >= 100, got {max_particles}")
    if not max_collisions > 0:
        raise ParameterError(f"max-collisions: must be > 0, got {max_collisions:g}")
    from granmix.explore._jobs import Limits
    from granmix._reproduce import default_cache_dir

    root = None if no_cache else (Path(cache) if cache else default_cache_dir()) / "dsmc"
    serve(host, port, open_browser=not no_browser, cache_dir=root,
          limits=Limits(max_particles=max_particles, max_collisions=max_collisions))


__all__ = ["explore", "serve"]
