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
    if version == 2:   # CAMPUS_SCHEMA_VERSION, defined below with the campus format
        raise ConfigError(f"{p}: a campus project (several surveys); build it with navgis export --project {p.name}")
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


# A campus project (schema 2): the campus's configuration (edits and control points apply to the whole
# map), and its surveys, each with a name, a note and its own config table over the campus's (its
# georeference overrides, its import roles, its rig). The surveys' dates are their recordings'.
CAMPUS_SCHEMA_VERSION = 2
SURVEY_KEYS = ("path", "name", "note", "config")


@dataclass(frozen=True)
class ProjectSurvey:
    path: Path
    name: str
    config: NavgisConfig
    note: str = ""
    overrides: dict[str, Any] | None = None     # its own config table, as written (what save keeps)


@dataclass(frozen=True)
class CampusProject:
    path: Path
    config: NavgisConfig
    surveys: tuple[ProjectSurvey, ...]
    table: dict[str, Any] | None = None          # the campus config table, as written


def _read_toml(path: str | Path) -> tuple[Path, dict[str, Any]]:
    from .inputs import regular_file

    p = regular_file(path, "a navgis project (TOML)", 10_000_000)
    try:
        return p, tomllib.loads(p.read_text(encoding="utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{p}: not a navgis project (TOML expected): {str(err)[:200]}") from None
    except RecursionError:
        raise ConfigError(f"{p}: not a navgis project: tables or arrays nested too deep") from None


def is_campus_project(path: str | Path) -> bool:
    return _read_toml(path)[1].get("schema_version") == CAMPUS_SCHEMA_VERSION


def load_campus_project(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> CampusProject:
    from .config import merged

    p, data = _read_toml(path)
    if data.get("schema_version") != CAMPUS_SCHEMA_VERSION:
        raise ConfigError(f"{p}: campus project schema_version {data.get('schema_version')!r}; expected "
                          f"{CAMPUS_SCHEMA_VERSION} (a one-survey project is version {SCHEMA_VERSION})")
    unknown = sorted(set(data) - {"schema_version", "surveys", "config"})
    if unknown:
        raise ConfigError(f"{p}: unknown campus project key(s) {', '.join(unknown)}; expected schema_version, "
                          "config, [[surveys]]")
    table = data.get("config", {})
    if not isinstance(table, dict) or not isinstance(data.get("surveys", []), list):
        raise ConfigError(f"{p}: 'config' must be a table and 'surveys' an array of tables ([[surveys]])")
    campus = load_config(None, list(overrides), base=table, base_source=f"{p} [config]")
    from .campus_control import need_surveys

    need_surveys(campus.georef.control_points, f"{p} [config]")
    surveys = []
    for k, entry in enumerate(data.get("surveys", [])):
        where = f"{p} [[surveys]] {k + 1}"
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            raise ConfigError(f"{where}: 'path' (the recording) is missing")
        extra = sorted(set(entry) - set(SURVEY_KEYS))
        if extra:
            raise ConfigError(f"{where}: unknown key(s) {', '.join(extra)}; expected {', '.join(SURVEY_KEYS)}")
        own = entry.get("config", {})
        if not isinstance(own, dict):
            raise ConfigError(f"{where}: 'config' must be a table of the keys this survey sets over the campus's")
        survey = Path(entry["path"])
        survey = survey if survey.is_absolute() else (p.parent / survey).resolve()
        if not survey.exists():
            raise InputError(f"{where}: {survey} is not there any more (moved or renamed?); put it back or edit its path")
        cfg = load_config(None, list(overrides), base=merged(table, own), base_source=f"{where} [config]")
        surveys.append(ProjectSurvey(survey, str(entry.get("name") or survey.stem), cfg, str(entry.get("note", "")), own))
    if not surveys:
        raise ConfigError(f"{p}: the campus project lists no surveys; add one with navgis export --project {p.name} --add SURVEY")
    return CampusProject(p, campus, tuple(surveys), table)


def save_campus_project(path: str | Path, config_table: dict[str, Any], surveys: list[ProjectSurvey],
                        overwrite: bool = True) -> Path:
    """Written atomically, paths relative to the project where they can be; what is written must read back."""
    from .export.atomic import atomic_path

    p = Path(path)
    rows = []
    for s in surveys:
        try:
            stored = os.path.relpath(Path(s.path).resolve(), p.parent.resolve())
        except ValueError:
            stored = str(Path(s.path).resolve())
        row: dict[str, Any] = {"path": stored, "name": s.name}
        if s.note:
            row["note"] = s.note
        if s.overrides:
            row["config"] = s.overrides
        rows.append(row)
    text = tomli_w.dumps({"schema_version": CAMPUS_SCHEMA_VERSION, "config": config_table, "surveys": rows})
    config_from_dict(tomllib.loads(text)["config"], str(p))
    with atomic_path(p, overwrite) as tmp:
        tmp.write_text("# navgis campus project: its surveys, and the configuration they share\n" + text, encoding="utf-8")
    return p


def add_campus_survey(project: Path, survey: Path, note: str = "") -> None:
    """The project with `survey` appended (its store then processes it alone on the next build)."""
    proj = load_campus_project(project)
    if any(s.path.resolve() == Path(survey).resolve() for s in proj.surveys):
        raise InputError(f"{survey} is in {project.name} already")
    listed = list(proj.surveys) + [ProjectSurvey(Path(survey).resolve(), Path(survey).stem, proj.config, note)]
    save_campus_project(project, proj.table or {}, listed)
