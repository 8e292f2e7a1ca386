"""Project files: a survey, the configuration in force (georeference and control points included),
and a schema version; what `navgis export --project` reads and the desktop app saves.

TOML, because people read and diff them; the config table is the same as a config file's, so a
project is a config file plus the survey it belongs to. Paths are stored relative to the project
file when they can be, so a folder with a project and its survey can be moved as a whole.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from .config import NavgisConfig, config_from_dict, load_config
from .errors import ConfigError, InputError

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Project:
    path: Path
    survey: Path
    config: NavgisConfig


def _config_table(config: NavgisConfig) -> dict[str, Any]:
    return config.model_dump(mode="json", exclude_none=True)


def load_project(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Project:
    from .inputs import regular_file

    p = regular_file(path, "a navgis project (TOML)", 10_000_000)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise InputError(f"{p}: project file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{p}: not a navgis project (TOML expected): {str(err)[:200]}") from None
    except RecursionError:
        raise ConfigError(f"{p}: not a navgis project: tables or arrays nested too deep") from None
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ConfigError(f"{p}: project schema_version {version!r}; this navgis reads version {SCHEMA_VERSION}")
    unknown = sorted(set(data) - {"schema_version", "survey", "config"})
    if unknown:
        raise ConfigError(f"{p}: unknown project key(s) {', '.join(unknown)}; expected schema_version, survey, config")
    if not isinstance(data.get("survey"), str):
        raise ConfigError(f"{p}: 'survey' (the path of the recording) is missing")
    survey = Path(data["survey"])
    if not survey.is_absolute():
        survey = (p.parent / survey).resolve()
    if not survey.exists():
        raise InputError(f"{p}: its survey {survey} is not there any more (moved or renamed?); "
                         f"put it back or edit 'survey' in the project")
    if survey.resolve() == p.resolve() or survey.suffix.lower() == ".toml":
        raise InputError(f"{p}: its survey is {survey}, a project or config file; 'survey' must name a recording")
    cfg = load_config(None, list(overrides), base=data.get("config", {}), base_source=f"{p} [config]")
    return Project(p, survey, cfg)


def save_project(path: str | Path, survey: str | Path, config: NavgisConfig, overwrite: bool = True) -> Path:
    """Write atomically: a failed save leaves the previous project as it was."""
    from .export.atomic import atomic_path

    p = Path(path)
    survey = Path(survey).resolve()
    try:
        stored = os.path.relpath(survey, p.parent.resolve())
    except ValueError:  # another drive (Windows)
        stored = str(survey)
    text = tomli_w.dumps({"schema_version": SCHEMA_VERSION, "survey": stored, "config": _config_table(config)})
    config_from_dict(tomllib.loads(text)["config"], str(p))  # what is written must read back
    with atomic_path(p, overwrite) as tmp:
        tmp.write_text("# navgis project\n" + text, encoding="utf-8")
    return p
