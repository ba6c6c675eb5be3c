"""The what-if's parameter set: a preset file, a preset name, or the recorded parameters,
with single fields changed on top.

    whatif_params("soft.json", recorded)                 # a preset file (.json / .toml)
    whatif_params("soft", recorded, presets="presets")   # presets/soft.json or .toml
    whatif_params("recorded", recorded, ["beta2=0.05"])  # the recorded ones, one change

A preset is a whole parameter set (fields it leaves out take their defaults, as everywhere
in the project); `changed_fields` says which fields then differ from the recorded ones.
Every failure is a WhatIfError that names the preset and what is wrong with it.
"""

from __future__ import annotations

from pathlib import Path

from tacdexgrasp.control.params import ControllerParams, read_preset
from tacdexgrasp.core.safe_load import parse_text
from tacdexgrasp.whatif.replay import WhatIfError

RECORDED = "recorded"
"""The preset name that means the recorded parameters (those at the first transport tick)."""

SUFFIXES = (".json", ".toml")


def _preset_file(spec: str, presets: Path | None) -> Path:
    path = Path(spec).expanduser()
    if path.suffix.lower() in SUFFIXES or path.parent != Path("."):
        if not path.is_file():
            raise WhatIfError(f"preset {spec!r}: no such file")
        return path
    folder = Path(presets).expanduser() if presets is not None else None
    if folder is not None:
        for suffix in SUFFIXES:
            if (folder / f"{spec}{suffix}").is_file():
                return folder / f"{spec}{suffix}"
    names = sorted(p.stem for s in SUFFIXES for p in folder.glob(f"*{s}")) if folder else []
    where = f"in {folder}/ (presets there: {', '.join(names) or 'none'})" if folder else ""
    raise WhatIfError(
        f"preset {spec!r}: not a file{' nor a preset ' + where if where else ''}; give a "
        f".json or .toml preset file, a preset name with --presets DIR, or {RECORDED!r}"
    )


def _value(text: str):
    """A --set value: a JSON number, true / false, or else the text itself."""
    try:
        return parse_text(text, "json", "--set")  # nesting scanned first, numbers finite
    except ValueError:
        return text


def parse_changes(items) -> dict:
    """{field: value} from "FIELD=VALUE" texts (flat ControllerParams names)."""
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        if not sep or not name.strip():
            raise WhatIfError(f"--set {item!r}: write FIELD=VALUE, e.g. beta2=0.05")
        out[name.strip()] = _value(value.strip())
    return out


def whatif_params(
    spec: str, recorded: ControllerParams, changes=(), presets=None
) -> ControllerParams:
    """The what-if's ControllerParams (see module doc); `changes` "FIELD=VALUE" texts."""
    if spec == RECORDED:
        params = recorded
    else:
        path = _preset_file(str(spec), presets)
        try:
            params = read_preset(path).params
        except (ValueError, OSError) as exc:
            raise WhatIfError(f"preset {spec!r}: {exc}") from None
    fields = parse_changes(changes)
    if fields:
        try:
            params = params.with_changes(**fields)
        except (ValueError, TypeError) as exc:
            raise WhatIfError(f"--set: {exc}") from None
    return params


def changed_fields(recorded: ControllerParams, whatif: ControllerParams) -> dict:
    """{flat field name: [recorded value, what-if value]} of the fields that differ."""
    a, b = recorded.flat(), whatif.flat()
    return {k: [a[k], b[k]] for k in a if a[k] != b[k]}
