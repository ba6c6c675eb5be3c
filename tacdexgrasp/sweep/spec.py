"""The sweep file: what a parameter sweep runs, checked whole before any episode starts.

A sweep file is TOML (docs/sweep.md has the full format):

    objects = ["tissue", "bottle", "my_objects/mug.toml"]   # names or object files
    methods = ["tacdexgrasp"]       # optional; default: the default method
    scenarios = ["transport"]       # optional; "disturb" = the six directions
    rigs = ["realistic"]            # optional; rig variation: realistic and/or ideal
    seeds = [0, 1, 2]               # a list, or N for 0 .. N-1
    base = "preset.json"            # optional: the preset the sweep changes

    [params]                        # any ControllerParams field, flat ("beta1") or by block
    beta1 = [0.02, 0.05, 0.2]       # a grid: these values
    beta2 = {low = 0.001, high = 0.1, num = 3, log = true}   # a range: 3 values, log-spaced

    [search]
    kind = "grid"                   # or "random": `samples` draws from the ranges and lists
    samples = 20
    seed = 0

    [objective]
    kind = "success"                # or "f_max" (lowest F_max/G with success >= min_success)
    min_success = 1.0               # or "pareto" (the knee of the Pareto front)

Object files are taken relative to the sweep file's folder when they lie there, else
relative to the working directory. A bad field raises SweepFileError (a ValueError) naming
the file, the field and what is valid.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from tacdexgrasp.control.params import BLOCKS, OWNER, ControllerParams
from tacdexgrasp.control.registry import DEFAULT_METHOD, METHODS
from tacdexgrasp.core.safe_load import read_document
from tacdexgrasp.evaluation.bench import DEFAULT_RIG, Job
from tacdexgrasp.objects import BUILTIN_OBJECTS
from tacdexgrasp.runtime.scenarios import DISTURB_SCENARIOS, SCENARIOS
from tacdexgrasp.runtime.validation import check_choice, resolve_objects, rig_kinds

TOP_FIELDS = ("objects", "methods", "scenarios", "rigs", "seeds", "base", "params", "search",
              "objective")
"""Fields a sweep file may have."""

SEARCH_KINDS = ("grid", "random")
OBJECTIVES = ("success", "f_max", "pareto")
RANGE_KEYS = ("low", "high", "num", "log")
MAX_PARAM_SETS = 100_000
"""Most parameter sets a sweep may expand to (a guard against a typo in a grid); a grid's
size and a random search's `samples` are checked against it before any set is built."""

MAX_EPISODES = 20_000
"""Most episodes a sweep may have unless `max_episodes` (`sweep --max-episodes K`) allows
more: its size (parameter sets x rigs x scenarios x methods x objects x seeds) is computed
from the file before anything is built (a day of episodes on 8 cores is about 20,000)."""

HARD_MAX_EPISODES = 10_000_000
"""Most episodes `max_episodes` may allow."""


class SweepFileError(ValueError):
    """A sweep file that cannot run; the message names the file, the field and what is valid."""


def _one_line(text) -> str:
    return " ".join(str(text).split())


def field_kind(name: str) -> str:
    """The type of a ControllerParams field by flat name: "float", "int", "bool" or "str"."""
    if name == "contact_threshold":
        return "float"
    cls = BLOCKS[OWNER[name]]
    kind = {f.name: f.type for f in fields(cls)}[name]
    return kind if isinstance(kind, str) else kind.__name__


def param_names() -> list[str]:
    """Every ControllerParams field by flat name, in ControllerParams.flat() order."""
    return list(ControllerParams().flat())


@dataclass(frozen=True)
class Range:
    """A parameter range: `num` values from low to high for a grid (log-spaced with `log`),
    or uniform (log-uniform) draws for a random search."""

    low: float
    high: float
    log: bool = False
    num: int | None = None


@dataclass(frozen=True)
class ParamSet:
    """One parameter set: the swept fields' values (`changes`, flat names) on the base, and
    `key`, a digest of the values that differ from the defaults (the same parameters give
    the same key, however the file wrote them)."""

    key: str
    changes: dict
    params: ControllerParams

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={_fmt(v)}" for k, v in self.changes.items()) or "base"


def _fmt(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def params_key(params: ControllerParams) -> str:
    """A short stable digest of `params`: of the fields whose values differ from the
    defaults (a field added to ControllerParams later, at its default, keeps the keys of
    earlier results)."""
    default = ControllerParams().flat()
    changed = {k: v for k, v in params.flat().items() if default.get(k) != v}
    text = json.dumps(changed, sort_keys=True, default=str)
    return "p" + hashlib.sha1(text.encode()).hexdigest()[:10]


@dataclass(frozen=True)
class Search:
    kind: str = "grid"
    samples: int | None = None
    seed: int = 0


@dataclass(frozen=True)
class Objective:
    """How the report picks the best parameter set (docs/sweep.md)."""

    kind: str = "success"
    min_success: float = 1.0


@dataclass(frozen=True)
class Task:
    """One episode of a sweep."""

    param_set: ParamSet
    object: str
    source: str
    method: str
    scenario: str
    rig: str
    seed: int

    @property
    def key(self) -> tuple:
        """What identifies the episode in the results (resume skips keys already there)."""
        return (self.param_set.key, self.object, self.method, self.scenario, self.rig,
                self.seed)

    def job(self) -> Job:
        """The bench's job for this episode: the same episode as `tacdexgrasp run`."""
        return Job(self.source, self.method, self.seed, self.scenario, None, self.rig,
                   self.param_set.params)


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep: the cartesian product of its param sets, rigs, scenarios, methods,
    objects and seeds is the list of episodes (`tasks`)."""

    source: str
    objects: dict[str, str]
    methods: tuple[str, ...]
    scenarios: tuple[str, ...]
    rigs: tuple[str, ...]
    seeds: tuple[int, ...]
    param_sets: tuple[ParamSet, ...]
    search: Search = field(default_factory=Search)
    objective: Objective = field(default_factory=Objective)
    base_label: str = "default"
    swept: tuple[str, ...] = ()

    def tasks(self) -> list[Task]:
        return [
            Task(ps, name, src, m, sc, rig, seed)
            for ps in self.param_sets
            for rig in self.rigs
            for sc in self.scenarios
            for m in self.methods
            for name, src in self.objects.items()
            for seed in self.seeds
        ]

    @property
    def n_episodes(self) -> int:
        return (len(self.param_sets) * len(self.rigs) * len(self.scenarios) * len(self.methods)
                * len(self.objects) * len(self.seeds))

    def meta(self) -> dict:
        """What the results file records about the sweep (for the report)."""
        return {
            "source": self.source,
            "objective": {"kind": self.objective.kind, "min_success": self.objective.min_success},
            "search": {"kind": self.search.kind, "samples": self.search.samples,
                       "seed": self.search.seed},
            "swept": list(self.swept),
            "base": self.base_label,
        }


def load_sweep(path, max_episodes: int | None = None) -> SweepSpec:
    """Read and check a sweep file (TOML); SweepFileError names the field and what is valid.
    max_episodes: the episodes the run may do (allows a sweep larger than MAX_EPISODES)."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise SweepFileError(f"{where}: sweep file not found" if not path.exists()
                             else f"{where}: not a file")
    data = read_document(path, "sweep file", "TOML", error=SweepFileError, where=where)
    return parse_sweep(data, where, path.resolve().parent, max_episodes)


def parse_sweep(data: dict, source: str = "<sweep>", folder=None,
                max_episodes: int | None = None) -> SweepSpec:
    """Check sweep data (a TOML table); `folder`: where relative object and base files are
    looked for first (default: the working directory). Its size is checked against
    MAX_EPISODES (or `max_episodes`, when larger) before a parameter set is built."""
    folder = Path(folder) if folder is not None else Path.cwd()

    def fail(fld: str, msg) -> SweepFileError:
        msg = _one_line(msg)
        if msg.startswith(f"{fld}: "):
            msg = msg[len(fld) + 2:]
        return SweepFileError(f"{source}: {fld}: {msg}")

    if not isinstance(data, dict):
        raise SweepFileError(f"{source}: a sweep file is a table of fields")
    unknown = [k for k in data if k not in TOP_FIELDS]
    if unknown:
        raise SweepFileError(
            f"{source}: unknown field {unknown[0]!r}; valid: {', '.join(TOP_FIELDS)}"
        )
    # objects
    if "objects" not in data:
        raise fail("objects", "missing; give a list of object names or files, e.g. "
                   "objects = [\"tissue\", \"my_objects/mug.toml\"]")
    objs = _strings(data["objects"], "objects", fail)
    try:
        objects = resolve_objects([_local(o, folder) for o in objs])
    except (ValueError, FileNotFoundError) as exc:
        raise fail("objects", exc) from None
    methods = tuple(_checked(data, "methods", [DEFAULT_METHOD], METHODS, fail))
    names = []
    for name in _strings(data.get("scenarios", ["transport"]), "scenarios", fail):
        names.extend(DISTURB_SCENARIOS if name == "disturb" else [name])
    try:
        scenarios = tuple(
            dict.fromkeys(check_choice("scenarios", s, (*SCENARIOS, "disturb")) for s in names)
        )
    except ValueError as exc:
        raise fail("scenarios", exc) from None
    rigs = tuple(_checked(data, "rigs", [DEFAULT_RIG], rig_kinds(), fail))
    seeds = _seeds(data, fail)
    # base preset
    base, base_label = ControllerParams(), "default"
    if "base" in data:
        if not isinstance(data["base"], str):
            raise fail("base", "must be a preset file (.json or .toml)")
        base_path = _local(data["base"], folder)
        try:
            base = ControllerParams.load(base_path)
        except (ValueError, FileNotFoundError) as exc:
            raise fail("base", exc) from None
        base_label = data["base"]
    search = _search(data.get("search", {}), fail)
    objective = _objective(data.get("objective", {}), fail)
    domains = _domains(data.get("params", {}), base, search, fail)
    sizes = dict(params=_n_param_sets(domains, search, fail), rigs=len(rigs),
                 scenarios=len(scenarios), methods=len(methods), objects=len(objects),
                 seeds=len(seeds))
    _check_size(sizes, max_episodes, fail)
    seeds = tuple(seeds)  # a count was a range until the size was known
    param_sets = _param_sets(domains, base, search, fail)
    return SweepSpec(source, objects, methods, scenarios, rigs, seeds, tuple(param_sets),
                     search, objective, base_label, tuple(domains))


def _local(item: str, folder: Path) -> str:
    """A file named relative to the sweep file's folder when it lies there."""
    key = item.strip().lower().replace(" ", "_").replace("-", "_")
    if key in BUILTIN_OBJECTS:
        return item
    path = Path(item).expanduser()
    if not path.is_absolute() and (folder / path).exists():
        return str(folder / path)
    return item


def _strings(value, fld, fail) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise fail(fld, f"must be a list of names, got {value!r}")
    if not value:
        raise fail(fld, "give at least one name")
    return list(dict.fromkeys(v.strip() for v in value))


def _checked(data, fld, default, valid, fail) -> list[str]:
    out = []
    for name in _strings(data.get(fld, default), fld, fail):
        try:
            out.append(check_choice(fld, name, valid))
        except ValueError as exc:
            raise fail(fld, exc) from None
    return out


def _seeds(data, fail) -> tuple[int, ...]:
    if "seeds" not in data:
        raise fail("seeds", "missing; give a list of seeds (integers >= 0), e.g. seeds = "
                   "[0, 1, 2], or a count N for seeds 0 .. N-1")
    value = data["seeds"]
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= HARD_MAX_EPISODES:
            raise fail("seeds", f"a count must be in [1, {HARD_MAX_EPISODES}], got {value}")
        return range(value)  # sized before any episode is listed
    if (not isinstance(value, list) or not value
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)):
        raise fail("seeds", f"must be a non-empty list of integers >= 0 or a count N, "
                   f"got {value!r}")
    return tuple(dict.fromkeys(value))


def _search(value, fail) -> Search:
    if not isinstance(value, dict):
        raise fail("search", "must be a table: [search] kind = \"grid\" or \"random\"")
    unknown = set(value) - {"kind", "samples", "seed"}
    if unknown:
        raise fail("search", f"unknown key {sorted(unknown)[0]!r}; valid: kind, samples, seed")
    kind = value.get("kind", "grid")
    if kind not in SEARCH_KINDS:
        raise fail("search.kind", f"unknown kind {kind!r}; valid: {', '.join(SEARCH_KINDS)}")
    samples = value.get("samples")
    seed = value.get("seed", 0)
    if kind == "random":
        if (isinstance(samples, bool) or not isinstance(samples, int)
                or not 1 <= samples <= MAX_PARAM_SETS):
            raise fail("search.samples", f"a random search needs samples = N (an integer "
                       f"in [1, {MAX_PARAM_SETS}]), got {samples!r}")
    elif samples is not None:
        raise fail("search.samples", "only a random search draws samples (kind = \"random\")")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise fail("search.seed", f"must be an integer >= 0, got {seed!r}")
    return Search(kind, samples, seed)


def _objective(value, fail) -> Objective:
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, dict):
        raise fail("objective", f"must be one of {', '.join(OBJECTIVES)} or a table")
    unknown = set(value) - {"kind", "min_success"}
    if unknown:
        raise fail("objective", f"unknown key {sorted(unknown)[0]!r}; valid: kind, min_success")
    kind = value.get("kind", "success")
    if kind not in OBJECTIVES:
        raise fail("objective.kind", f"unknown kind {kind!r}; valid: {', '.join(OBJECTIVES)}")
    ms = value.get("min_success", 1.0)
    if isinstance(ms, bool) or not isinstance(ms, (int, float)) or not 0.0 <= ms <= 1.0:
        raise fail("objective.min_success", f"must be a number in [0, 1], got {ms!r}")
    return Objective(kind, float(ms))


def _flat_params(table: dict, fail) -> dict:
    """[params] with block tables ([params.allocator] beta1 = ...) as flat names."""
    if not isinstance(table, dict):
        raise fail("params", "must be a table of ControllerParams fields")
    out = {}
    for name, value in table.items():
        if name in BLOCKS and isinstance(value, dict) and not set(value) <= set(RANGE_KEYS):
            for sub, v in value.items():
                if OWNER.get(sub) != name:
                    valid = [f.name for f in fields(BLOCKS[name])]
                    raise fail(f"params.{name}.{sub}", f"unknown {name} parameter; valid: "
                               f"{', '.join(valid)}")
                out[sub] = v
        elif name in OWNER or name == "contact_threshold":
            out[name] = value
        else:
            raise fail(f"params.{name}", f"unknown parameter; valid: {', '.join(param_names())} "
                       f"(flat names, or by block: {', '.join(BLOCKS)})")
    return out


def _field(name: str):
    if name == "contact_threshold":
        return ControllerParams, {f.name: f for f in fields(ControllerParams)}[name]
    cls = BLOCKS[OWNER[name]]
    return cls, {f.name: f for f in fields(cls)}[name]


def _value(name: str, value, base: ControllerParams, fail):
    """One value of a field, typed as the field is and within its own range (what ties two
    fields together, such as gamma_low < gamma_up, is checked on each whole set)."""
    kind = field_kind(name)
    where = f"params.{name}"
    cls, f = _field(name)
    if kind in ("float", "int"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail(where, f"{cls.__name__}.{name} must be a number, got {value!r}")
        if kind == "float":
            value = float(value)
        elif float(value).is_integer():
            value = int(value)
        else:
            raise fail(where, f"{cls.__name__}.{name} must be a whole number, got {value!r}")
        lo, hi = f.metadata.get("range", (0.0, math.inf))
        if not (math.isfinite(value) and lo <= value <= hi):
            raise fail(where, f"{cls.__name__}.{name} must be in [{lo:g}, {hi:g}], "
                       f"got {value!r}")
        return value
    if kind == "bool" and not isinstance(value, bool):
        raise fail(where, f"{cls.__name__}.{name} must be true or false, got {value!r}")
    try:
        base.with_changes(**{name: value})  # a choice (solver, tracking, ...)
    except (TypeError, ValueError) as exc:
        raise fail(where, exc) from None
    return value


def _domains(table, base, search: Search, fail) -> dict[str, list | Range]:
    out: dict[str, list | Range] = {}
    for name, value in _flat_params(table, fail).items():
        if isinstance(value, dict):
            out[name] = _range(name, value, base, search, fail)
        elif isinstance(value, list):
            if not value:
                raise fail(f"params.{name}", "an empty list; give at least one value")
            out[name] = list(dict.fromkeys(_value(name, v, base, fail) for v in value))
        else:
            out[name] = [_value(name, value, base, fail)]
    return out


def _range(name, table, base, search: Search, fail) -> Range:
    where = f"params.{name}"
    unknown = set(table) - set(RANGE_KEYS)
    if unknown:
        raise fail(where, f"unknown range key {sorted(unknown)[0]!r}; a range is "
                   "{low = A, high = B, num = N (grid), log = true|false}")
    kind = field_kind(name)
    if kind not in ("float", "int"):
        raise fail(where, f"a range needs a numeric field; {name} is {kind}: give a list")
    if "low" not in table or "high" not in table:
        raise fail(where, "a range needs low and high")
    lo = _value(name, table["low"], base, fail)
    hi = _value(name, table["high"], base, fail)
    if not lo < hi:
        raise fail(where, f"low ({lo}) must be below high ({hi})")
    log = table.get("log", False)
    if not isinstance(log, bool):
        raise fail(where, f"log must be true or false, got {log!r}")
    if log and lo <= 0:
        raise fail(where, f"a log range needs low > 0, got {lo}")
    num = table.get("num")
    if search.kind == "grid":
        if (isinstance(num, bool) or not isinstance(num, int)
                or not 1 <= num <= MAX_PARAM_SETS):
            raise fail(where, f"a grid range needs num = N (an integer in [1, "
                       f"{MAX_PARAM_SETS}]), got {num!r}; or set [search] kind = \"random\"")
    elif num is not None:
        raise fail(where, "num is for a grid; a random search draws `samples` values")
    return Range(float(lo), float(hi), log, num)


def _round(name: str, x: float):
    if field_kind(name) == "int":
        return int(round(x))
    return float(f"{x:.6g}")


def _grid_values(name: str, dom) -> list:
    if isinstance(dom, list):
        return dom
    if dom.num == 1:
        return [_round(name, dom.low)]
    space = np.geomspace if dom.log else np.linspace
    return list(dict.fromkeys(_round(name, x) for x in space(dom.low, dom.high, dom.num)))


def _draw(name: str, dom, rng: np.random.Generator):
    if isinstance(dom, list):
        return dom[int(rng.integers(len(dom)))]
    if dom.log:
        x = math.exp(rng.uniform(math.log(dom.low), math.log(dom.high)))
    else:
        x = rng.uniform(dom.low, dom.high)
    return _round(name, min(max(x, dom.low), dom.high))


def _n_param_sets(domains, search: Search, fail) -> int:
    """The most parameter sets the domains expand to (repeats after rounding are fewer),
    computed without building them; more than MAX_PARAM_SETS is refused."""
    if search.kind == "random":
        return int(search.samples)
    total = math.prod(len(d) if isinstance(d, list) else int(d.num) for d in domains.values())
    if total > MAX_PARAM_SETS:
        raise fail("params", f"the grid has {total} parameter sets, more than "
                   f"{MAX_PARAM_SETS}; use [search] kind = \"random\"")
    return total


def _check_size(sizes: dict[str, int], max_episodes: int | None, fail) -> None:
    """Refuse a sweep of more than MAX_EPISODES episodes unless `max_episodes` allows it."""
    total = math.prod(sizes.values())
    limit = max(MAX_EPISODES, max_episodes or 0)
    if total > limit:
        parts = " x ".join(f"{n} {k}" for k, n in sizes.items())
        raise fail("size", f"the sweep has {total} episodes ({parts}), more than the "
                   f"{limit} allowed; shrink it, or allow them with --max-episodes {total} "
                   f"(at most {HARD_MAX_EPISODES})")


def _param_sets(domains, base: ControllerParams, search: Search, fail) -> list[ParamSet]:
    names = list(domains)
    if search.kind == "grid":
        axes = [_grid_values(n, domains[n]) for n in names]
        total = math.prod(len(a) for a in axes)
        if total > MAX_PARAM_SETS:
            raise fail("params", f"the grid has {total} parameter sets, more than "
                       f"{MAX_PARAM_SETS}; use [search] kind = \"random\"")
        combos = list(itertools.product(*axes))
    else:
        rng = np.random.default_rng(search.seed)
        combos = [tuple(_draw(n, domains[n], rng) for n in names) for _ in range(search.samples)]
    out: dict[str, ParamSet] = {}
    for combo in combos:
        changes = dict(zip(names, combo, strict=True))
        try:
            params = base.with_changes(**changes)
        except (TypeError, ValueError) as exc:
            label = ", ".join(f"{k}={v}" for k, v in changes.items())
            raise fail("params", f"the set {label} is invalid: {_one_line(exc)}") from None
        key = params_key(params)
        out.setdefault(key, ParamSet(key, changes, params))
    return list(out.values())
