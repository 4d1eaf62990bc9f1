"""The web console's page: ``static/index.html``, self-contained (no CDN: works on a closed network)."""

from importlib.resources import files

PAGE = files("pronghorn.console").joinpath("static/index.html").read_text(encoding="utf-8")
