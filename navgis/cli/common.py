"""What every command shares: error reporting, progress bars, survey loading."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..errors import NavgisError


def report_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn navgis errors into one line on stderr and exit 1; never show a traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except NavgisError as err:
            click.echo(f"navgis: error: {err}", err=True)
            sys.exit(1)
        except (click.exceptions.Exit, click.ClickException, KeyboardInterrupt):
            raise
        except MemoryError:
            click.echo("navgis: error: out of memory", err=True)
            sys.exit(1)
        except OSError as err:
            click.echo(f"navgis: error: {err.filename or ''}: {err.strerror or err}", err=True)
            sys.exit(1)
        except Exception as err:  # a bug: still one line, with how to get the details
            if "--debug" in sys.argv:
                raise
            click.echo(f"navgis: internal error: {type(err).__name__}: {err} (rerun with --debug for the traceback)", err=True)
            sys.exit(1)

    return wrapper


class StageBar:
    """A tqdm bar per pipeline stage on stderr; silent when stderr is not a terminal and quiet is set."""

    def __init__(self, quiet: bool = False) -> None:
        from tqdm import tqdm

        self._tqdm = tqdm
        self._bar = None
        self._stage = None
        self._quiet = quiet

    def __call__(self, stage: str, fraction: float) -> None:
        if self._quiet:
            return
        if stage != self._stage:
            self.close()
            self._stage = stage
            self._bar = self._tqdm(total=100, desc=f"{stage:>16}", file=sys.stderr, leave=False, disable=None,
                                   bar_format="{desc} {bar} {percentage:3.0f}%")
        assert self._bar is not None
        self._bar.n = int(round(100 * fraction))
        self._bar.refresh()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def load_survey(path: Path, config=None):  # noqa: ANN001, ANN201 - a NavgisConfig in, a Survey out
    from ..formats.detect import open_survey

    return open_survey(path, config)


def config_options(config_help: str = "TOML configuration."):  # noqa: ANN201 - a click decorator
    """--config, --set, --overwrite and -q, as every command that reads a config and writes files has them."""
    def decorate(f):  # noqa: ANN001, ANN202
        for option in reversed((
                click.option("--config", type=click.Path(path_type=Path), default=None, help=config_help),
                click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                             help="Override one config key. Repeatable."),
                click.option("--overwrite", is_flag=True, help="Replace existing outputs."),
                click.option("-q", "--quiet", is_flag=True))):
            f = option(f)
        return f
    return decorate
