"""``/docs`` (Swagger UI) and ``/redoc`` (ReDoc) served from assets inside the package.

Factory networks are often offline, so nothing in these pages comes from another host:
the scripts, styles and favicon are the npm packages' files vendored in ``static/``
(``static/README.md`` says which versions, with their licences), served under
:data:`ASSETS`. The pages hold no inline script (``swagger-init.js`` starts Swagger UI;
ReDoc starts itself from its ``<redoc spec-url>`` element), so their
Content-Security-Policy allows scripts from this origin only and images from this origin
or ``data:`` — which also stops ReDoc's footer from loading its logo from its CDN.
Swagger UI's online validator is off (it would call validator.swagger.io).
"""

from __future__ import annotations

from html import escape
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

STATIC = Path(__file__).with_name("static")
#: where the vendored assets are served
ASSETS = "/docs-assets"
#: the two libraries inject style attributes and run ReDoc's search in a blob: worker
CSP = ("default-src 'self'; script-src 'self'; img-src 'self' data:; "
       "style-src 'self' 'unsafe-inline'; font-src 'self' data:; worker-src 'self' blob:; "
       "connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'self'")

_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<link rel="icon" type="image/png" href="{assets}/swagger-ui/favicon-32x32.png">
{head}
</head>
<body>
{body}
</body>
</html>
"""


def _page(title: str, head: str, body: str) -> HTMLResponse:
    html = _PAGE.format(title=escape(title), assets=ASSETS, head=head, body=body)
    return HTMLResponse(html, headers={"Content-Security-Policy": CSP})


def install(app: FastAPI, openapi_url: str = "/openapi.json") -> None:
    """Serve the two documentation pages and their assets on ``app``."""
    app.mount(ASSETS, StaticFiles(directory=STATIC), name="docs-assets")
    title = f"{app.title} API"
    spec = escape(openapi_url, quote=True)

    @app.get("/docs", include_in_schema=False)
    def swagger() -> HTMLResponse:
        return _page(
            title, f'<link rel="stylesheet" href="{ASSETS}/swagger-ui/swagger-ui.css">',
            f'<div id="swagger-ui" data-openapi-url="{spec}"></div>\n'
            f'<script src="{ASSETS}/swagger-ui/swagger-ui-bundle.js"></script>\n'
            f'<script src="{ASSETS}/swagger-init.js"></script>')

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return _page(title, "", f'<redoc spec-url="{spec}"></redoc>\n'
                                f'<script src="{ASSETS}/redoc/redoc.standalone.js"></script>')
