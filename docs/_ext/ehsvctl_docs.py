"""Local Sphinx extension of the ehsvctl site.

* ``{click-help}``: the ``--help`` text of ``ehsvctl`` and of every command,
  rendered at build time (the CLI reference can never go stale).
* Executed tutorials: after a successful HTML build, the doctest builder runs on
  the same doctrees, so a stale ``{doctest}`` block fails the build.  Skip with
  ``-D ehsvctl_doctest=0`` for a quick local preview.
* Completeness: a name exported in ``ehsvctl.__all__`` that no API page
  documents is a warning (an error under ``-W``) naming the page to add it to.
"""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import click
from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)


class ClickHelp(SphinxDirective):
    """The help text of the ehsvctl command line, one section per command."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        import importlib
        import pkgutil

        import ehsvctl.cli
        from ehsvctl.cli._common import main_group as main

        # every ehsvctl/cli/*_cmd.py registers its command on import
        for mod in pkgutil.iter_modules(ehsvctl.cli.__path__):
            if mod.name.endswith("_cmd"):
                importlib.import_module(f"ehsvctl.cli.{mod.name}")
        out: list[nodes.Node] = []
        ctx = click.Context(main, info_name="ehsvctl", terminal_width=88)
        out.append(nodes.literal_block(text=main.get_help(ctx)))
        for name in main.list_commands(ctx):
            cmd = main.get_command(ctx, name)
            if cmd is None or cmd.hidden:
                continue
            sub = click.Context(cmd, info_name=name, parent=ctx, terminal_width=88)
            sec = nodes.section(ids=[f"ehsvctl-{name}"])
            sec += nodes.title(text=f"ehsvctl {name}")
            sec += nodes.literal_block(text=cmd.get_help(sub), language="text")
            out.append(sec)
        return out


def _check_api_complete(app: Sphinx, env: Any) -> None:
    import ehsvctl

    documented = set(env.get_domain("py").objects)
    for name in ehsvctl.__all__:
        if name.startswith("__"):
            continue
        if f"ehsvctl.{name}" not in documented:
            logger.warning(
                "ehsvctl.%s is exported in ehsvctl.__all__ but not documented: "
                "add it to an autosummary list in docs/api/index.md",
                name,
                type="ehsvctl",
                subtype="api",
            )


def _run_doctests(app: Sphinx, exc: Exception | None) -> None:
    if exc is not None or app.builder.name != "html" or not app.config.ehsvctl_doctest:
        return
    outdir = app.outdir.parent / "doctest"
    cmd = [sys.executable, "-m", "sphinx", "-b", "doctest", "-q", "-d", str(app.doctreedir)]
    cmd += [str(app.srcdir), str(outdir)]
    logger.info("running the tutorials' doctests: %s", " ".join(cmd))
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        report = outdir / "output.txt"
        detail = report.read_text() if report.exists() else r.stdout + r.stderr
        logger.warning(
            "a docs example is stale (doctest builder failed); fix the page or the "
            "code, the failing blocks are:\n%s",
            detail,
            type="ehsvctl",
            subtype="doctest",
        )
        app.statuscode = 1


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_config_value("ehsvctl_doctest", True, "", bool)
    app.add_directive("click-help", ClickHelp)
    app.connect("env-check-consistency", _check_api_complete)
    app.connect("build-finished", _run_doctests)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
