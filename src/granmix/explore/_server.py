"""The web application of ``granmix explore``: a small Starlette (ASGI) app.

Routes
------
``GET /``                  the page (``static/index.html``)
``GET /static/...``        its script and style, shipped with granmix
``GET /vendor/plotly.min.js``  plotly.js as shipped inside the ``plotly`` Python package
``GET /api/options``       the choices of the controls (heatings, chi models, closures, axes)
``GET /api/curve?QUERY``   the curve and the current point (JSON)
``GET /api/curve.csv?QUERY``  the curve as CSV
``POST /api/dsmc?QUERY&page=ID&particles=&collisions=&seed=``  start a DSMC check
``GET /api/dsmc/JOB``      its state, progress and result
``DELETE /api/dsmc/JOB``   cancel it

A bad query is answered with status 422 and ``{"errors": {control: message}}``
(every bad control that can be checked, each with its message), never a traceback.
Nothing is fetched from the network.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import socket
import threading
import time
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from granmix import __version__
from granmix.cli._options import CHI_CHOICES, HEATING_CHOICES, dump_json
from granmix.explore._curve import compute_curve
from granmix.explore._jobs import Jobs, Limits
from granmix.explore._state import (AXES, QUANTITIES, FieldError, FieldErrors, State,
                                   build_point, closures, parse_state, to_query)
from granmix.mixture import ParameterError

__all__ = ["create_app", "STATIC", "plotly_js_path", "running", "bind"]

STATIC = Path(__file__).resolve().parent / "static"


def plotly_js_path() -> Path:
    """plotly.min.js as the ``plotly`` package ships it (no network, no CDN)."""
    import plotly

    return Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"


def _json(payload, status: int = 200) -> Response:
    return Response(dump_json(payload), status_code=status, media_type="application/json")


def _errors(exc: Exception, status: int = 422) -> Response:
    if isinstance(exc, FieldErrors):  # every bad control at once
        return _json({"ok": False, "errors": exc.errors}, status)
    field = exc.field if isinstance(exc, FieldError) else "species"
    return _json({"ok": False, "errors": {field: str(exc)}}, status)


def _point(request: Request, limits: Limits):
    query = {k: v for k, v in request.query_params.items()}
    state = parse_state(query)
    species = len(state.mass.split(","))
    if species > limits.max_species:
        # a curve solves ~200 points of the N-species balance while the request waits
        raise FieldError("mass", f"mass: {species} species; the explorer draws at most "
                                 f"{limits.max_species} (granmix ratio takes more)")
    return build_point(state), query


def _curve_payload(point) -> dict:
    curve = compute_curve(point)
    return {"ok": True, "query": to_query(point.state), "curve": curve.to_dict()}


def create_app(cache_dir=None, limits: Limits = Limits()) -> Starlette:
    """The ASGI application; DSMC results are cached under ``cache_dir`` (None: no cache)."""
    jobs = Jobs(cache_dir, limits)

    async def index(request: Request):
        return FileResponse(STATIC / "index.html", media_type="text/html")

    async def plotly_js(request: Request):
        return FileResponse(plotly_js_path(), media_type="text/javascript")

    async def favicon(request: Request):
        return Response(status_code=204)

    async def options(request: Request):
        default = State()
        return _json({"version": __version__, "heatings": list(HEATING_CHOICES),
                      "chi": list(CHI_CHOICES), "closures": list(closures()),
                      "axes": AXES, "quantities": list(QUANTITIES),
                      "defaults": {**to_query(default), "alpha": default.alpha},
                      "limits": {"max_particles": limits.max_particles,
                                 "min_particles": limits.min_particles,
                                 "max_collisions": limits.max_collisions,
                                 "max_species": limits.max_species}})

    def curve(request: Request):
        try:
            point, _ = _point(request, limits)
            return _json(_curve_payload(point))
        except ParameterError as exc:
            return _errors(exc)

    def curve_csv(request: Request):
        try:
            point, _ = _point(request, limits)
            data = compute_curve(point)
        except ParameterError as exc:
            return Response(f"error: {exc}\n", status_code=422, media_type="text/plain")
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([point.axis] + data.series)
        for k, x in enumerate(data.x):
            writer.writerow([repr(x)] + ["" if not math.isfinite(row[k]) else repr(row[k])
                                         for row in data.y])
        name = "granmix-explore-" + point.axis + ".csv"
        return Response(buf.getvalue(), media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="{name}"'})

    def dsmc_start(request: Request):
        try:
            point, query = _point(request, limits)
            job = jobs.start(query.get("page", ""), point, query)
        except FieldError as exc:
            return _errors(exc, 409 if "already runs" in str(exc) else 422)
        except ParameterError as exc:
            return _errors(exc)
        return _json(job.to_dict(), 202)

    def dsmc_job(request: Request):
        job = jobs.get(request.path_params["job"])
        if job is None:
            return _json({"ok": False, "errors": {"dsmc": "dsmc: no such job"}}, 404)
        return _json(job.to_dict())

    def dsmc_cancel(request: Request):
        job = jobs.cancel(request.path_params["job"])
        if job is None:
            return _json({"ok": False, "errors": {"dsmc": "dsmc: no such job"}}, 404)
        return _json(job.to_dict())

    routes = [
        Route("/", index),
        Route("/vendor/plotly.min.js", plotly_js),
        Route("/favicon.ico", favicon),
        Route("/api/options", options),
        Route("/api/curve", curve),
        Route("/api/curve.csv", curve_csv),
        Route("/api/dsmc", dsmc_start, methods=["POST"]),
        Route("/api/dsmc/{job}", dsmc_job, methods=["GET"]),
        Route("/api/dsmc/{job}", dsmc_cancel, methods=["DELETE"]),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    app = Starlette(routes=routes)
    app.state.jobs = jobs
    return app


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on ``host:port`` (port 0: a free one)."""
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise ParameterError("host", f"cannot resolve {host!r}: {exc.strerror}") from None
    sock = socket.socket(info[0], socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(info[4])
    except OSError as exc:
        sock.close()
        raise ParameterError("port", f"cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.listen(64)
    return sock


@contextlib.contextmanager
def running(app=None, host: str = "127.0.0.1", port: int = 0, timeout: float = 30.0):
    """Serve ``app`` (default: :func:`create_app` without a cache) in a background thread;
    yield its URL, stop it on exit.  For tests and benchmarks."""
    import uvicorn


    sock = bind(host, port)
    server = uvicorn.Server(uvicorn.Config(app or create_app(), log_level="warning",
                                           lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    end = time.monotonic() + timeout
    while not server.started:
        if not thread.is_alive() or time.monotonic() > end:
            raise RuntimeError("the explore server did not start")
        time.sleep(0.01)
    try:
        yield f"http://{host}:{sock.getsockname()[1]}/"
    finally:
        server.should_exit = True
        thread.join(timeout)
        sock.close()
