"""Image scraper for the gallery: mdpkit's plots are ``Figure`` objects outside pyplot.

``mdpkit.plot`` builds :class:`matplotlib.figure.Figure` objects directly (no global pyplot
state), so sphinx-gallery's matplotlib scraper, which looks at pyplot's figure list, does not
see them. This scraper runs that one for pyplot figures, then saves every other ``Figure``
bound to a name in the example's globals that it has not saved before.
"""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

#: Figures already rendered, per example file (kept alive so their ids are not reused).
_SEEN: dict[str, list[Figure]] = {}


def figures(block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any]) -> str:
    """Render the figures a code block created; return the reST that shows them."""
    import matplotlib.pyplot as plt
    from sphinx_gallery.scrapers import figure_rst, matplotlib_scraper

    seen = _SEEN.setdefault(block_vars["src_file"], [])
    seen.extend(plt.figure(n) for n in plt.get_fignums())
    rst = matplotlib_scraper(block, block_vars, gallery_conf)
    paths = []
    for value in list(block_vars["example_globals"].values()):
        if isinstance(value, Figure) and not any(value is f for f in seen):
            path = next(block_vars["image_path_iterator"])
            value.savefig(path, dpi=110)
            seen.append(value)
            paths.append(path)
    if paths:
        rst += figure_rst(paths, gallery_conf["src_dir"])
    return rst
