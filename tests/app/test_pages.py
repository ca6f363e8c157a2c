"""The dashboard's plotly.js: the strict bundle (no eval under the CSP) of the version the Python
plotly package writes figures for."""
from __future__ import annotations

import re

from plotly.offline import get_plotlyjs_version

from app.pages import PLOTLY_JS


def test_vendored_plotly_is_the_strict_bundle_of_the_version_plotly_emits_for():
    head = PLOTLY_JS.read_bytes()[:300].decode()
    match = re.search(r"plotly\.js \(strict - minified\) v(\d+\.\d+\.\d+)", head)
    assert match, f"{PLOTLY_JS} is not plotly.js's strict bundle: {head[:120]!r}"
    assert match.group(1) == get_plotlyjs_version(), (
        f"{PLOTLY_JS.name} is plotly.js {match.group(1)}; the plotly package writes figures for "
        f"{get_plotlyjs_version()} (update it as frontend/vendor/README.md says)")
    assert (PLOTLY_JS.parent / "plotly.js-LICENSE").read_text().startswith("MIT License")
