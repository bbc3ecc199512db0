"""The packing service: ``deeppack serve`` (the ``[serve]`` extra: FastAPI on uvicorn).

- :mod:`.bins`: one bin's state (a :class:`~deeppack.types.PackState` moved only by
  :func:`deeppack.transition.step`), its history and its policy; no web framework.
- :mod:`.store`: the SQLite log (WAL, a synchronous commit of every placement before its answer,
  concurrent requests grouped into one transaction).
- :mod:`.app`: the HTTP API v1, the auth and body-size middleware, the web view at ``/``.
- ``static/``: the web view (plain HTML, CSS and JavaScript, no CDN).

Nothing outside this package imports it, and only :mod:`.app` imports FastAPI.
"""

from __future__ import annotations
