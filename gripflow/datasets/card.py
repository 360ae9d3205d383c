"""Loading and validating dataset cards (TOML files).

A card is a TOML file whose tables match the dataclasses in
:mod:`gripflow.datasets.card_specs`. A card may start from another with
``extends = "NAME"`` (a shipped card or a path relative to the card), so a
user's card can change only what differs. Every problem in a card is reported
at once, naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from gripflow.datasets.card_specs import OTHER_CAMERAS, Card
from gripflow.datasets.tasks import TASKS
from gripflow.errors import CardError

__all__ = ["card_digest", "card_from_dict", "card_to_dict", "known_cards", "load_card", "upgrade_layout"]

_CARDS = resources.files("gripflow.datasets") / "cards"


def known_cards() -> list[str]:
    """Names of the cards shipped with gripflow (files starting with ``_`` are bases)."""
    return sorted(p.name[:-5] for p in _CARDS.iterdir() if p.name.endswith(".toml") and not p.name.startswith("_"))


def _card_file(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    text = str(name_or_path)
    candidate = Path(text)
    if relative_to is not None and not candidate.is_absolute():
        candidate = relative_to / candidate
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise CardError(text, [f"card file not found: {candidate}"])
        return candidate
    shipped = _CARDS / f"{text}.toml"
    if not shipped.is_file():
        raise CardError(text, [f"unknown card {text!r}; known cards: {', '.join(known_cards())} (or pass a path to a .toml file)"])
    return Path(str(shipped))


def _merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_toml(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    if path.resolve() in seen:
        raise CardError(str(path), [f"extends loops back to {path}"])
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CardError(str(path), [f"not valid TOML: {exc}"]) from None
    except OSError as exc:
        raise CardError(str(path), [f"cannot read: {exc.strerror}"]) from None
    except UnicodeDecodeError as exc:
        raise CardError(str(path), [f"not a text file (byte {exc.start} is not UTF-8); a card is a TOML file"]) from None
    data = upgrade_layout(data)
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise CardError(str(path), ["extends: must be a card name or a path to a .toml file"])
    try:
        base_path = _card_file(parent, relative_to=path.parent) if parent.endswith(".toml") else _card_file(parent)
    except CardError as exc:
        raise CardError(str(path), [f"extends: {p}" for p in exc.problems]) from None
    return _merge(_read_toml(base_path, seen + (path.resolve(),)), data)


#: Keys of the first card layout (gripflow 0.1) that now live in their task's section: old → new.
_MOVED = {("gt_nodes",): ("rope", "gt_nodes"), ("appearance", "rope_color_jitter"): ("rope", "color_jitter"),
          ("sim", "length_tolerance"): ("rope", "length_tolerance")}


def upgrade_layout(data: Mapping) -> dict:
    """Card data of the first layout (rope keys at the top, as old episode headers carry) in today's.

    ``gt_nodes``, ``appearance.rope_color_jitter`` and ``sim.length_tolerance`` move into
    ``[rope]`` (as ``gt_nodes``, ``color_jitter`` and ``length_tolerance``); on a card of
    another kind they meant nothing and are dropped. Data already in today's layout is
    returned as it is (a copy).

    Examples
    --------
    >>> upgrade_layout({"kind": "rope", "gt_nodes": 16, "rope": {"links": 24}})
    {'kind': 'rope', 'rope': {'links': 24, 'gt_nodes': 16}}
    """
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in data.items()}
    for old, (section, key) in _MOVED.items():
        *parents, name = old
        table = out
        for part in parents:
            table = table.get(part) if isinstance(table, dict) else None
        if not isinstance(table, dict) or name not in table:
            continue
        value = table.pop(name)
        if out.get("kind", "rope") == "rope" and isinstance(out.get(section, {}), dict):
            out.setdefault(section, {}).setdefault(key, value)
    return out


def _parse_override(text: str) -> tuple[list[str], object]:
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise CardError("--set", [f"{text!r}: write overrides as section.key=value"])
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.strip().split("."), value


def load_card(name_or_path: str | Path, *, overrides: Mapping[str, object] | list[str] | None = None) -> Card:
    """Load and validate a dataset card.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped card name (see :func:`known_cards`) or a path to a TOML file.
    overrides : mapping or list of str, optional
        Values that replace the card's, as ``{"episode.waypoints_max": 5}`` or
        ``["episode.waypoints_max=5"]`` (values parsed as TOML).

    Returns
    -------
    Card

    Raises
    ------
    CardError
        Listing every problem found: unknown keys, wrong types, values out of range.

    Examples
    --------
    >>> card = load_card("rope-thin", overrides={"episode.waypoints_min": 4, "episode.waypoints_max": 6})
    >>> card.episode.waypoints_max
    6
    """
    path = _card_file(name_or_path)
    data = _read_toml(path)
    data.setdefault("name", path.stem)
    items = list(overrides.items()) if isinstance(overrides, Mapping) else [_parse_override(o) for o in overrides or []]
    for key, value in items:
        parts = key.split(".") if isinstance(key, str) else key
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise CardError(str(path), [f"{'.'.join(parts)}: {part} is not a table"])
        node[parts[-1]] = value
    return card_from_dict(data, source=str(path))


def card_from_dict(data: Mapping, *, source: str = "<card>") -> Card:
    """Build a :class:`Card` from plain data, reporting every problem at once."""
    problems: list[str] = []
    card = _build(Card, upgrade_layout(data), "", problems)
    if card is not None:
        problems.extend(_cross_checks(card))
    if problems:
        raise CardError(source, problems)
    return card


def card_to_dict(card: Card) -> dict:
    """The card as plain data (tuples as lists), the inverse of :func:`card_from_dict`."""
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if getattr(v, f.name) is not None}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v
    return plain(card)


def card_digest(card: Card) -> str:
    """A short, stable hash of the card's content (the same card gives the same digest)."""
    text = json.dumps(card_to_dict(card), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


def _check_scalar(value, t, meta: dict, where: str, problems: list[str]):
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        try:
            value = float(value)
        except OverflowError:
            problems.append(f"{where}: {value} is too large for a number")
            return None
    if t in (int, float) and (isinstance(value, bool) or not isinstance(value, t)):
        problems.append(f"{where}: expected {_type_name(t)}, got {type(value).__name__} {value!r}")
        return None
    if t is float and not math.isfinite(value):
        problems.append(f"{where}: {value!r} is not a finite number; give a real value")
        return None
    if t is str and not isinstance(value, str):
        problems.append(f"{where}: expected a string, got {type(value).__name__} {value!r}")
        return None
    if t is bool and not isinstance(value, bool):
        problems.append(f"{where}: expected true or false, got {value!r}")
        return None
    if "choices" in meta and value not in meta["choices"]:
        problems.append(f"{where}: {value!r} is not one of {', '.join(map(repr, meta['choices']))}")
    if "min" in meta and value < meta["min"]:
        problems.append(f"{where}: {value!r} is below the minimum {meta['min']}")
    if "max" in meta and value > meta["max"]:
        problems.append(f"{where}: {value!r} is above the maximum {meta['max']}")
    if "gt" in meta and not value > meta["gt"]:
        problems.append(f"{where}: {value!r} must be greater than {meta['gt']}")
    return value


def _check_value(value, t, meta: dict, where: str, problems: list[str]):
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        t = next(a for a in typing.get_args(t) if a is not type(None))
        origin = typing.get_origin(t)
    if dataclasses.is_dataclass(t):
        if not isinstance(value, Mapping):
            problems.append(f"{where}: expected a table [{where}], got {type(value).__name__}")
            return None
        return _build(t, value, where, problems)
    if origin is tuple and typing.get_args(t)[-1] is Ellipsis:  # a list of any length within min_len..max_len
        inner = typing.get_args(t)[0]
        lo, hi = meta.get("min_len", 0), meta.get("max_len", 10_000)
        if not isinstance(value, list) or not lo <= len(value) <= hi:
            problems.append(f"{where}: expected a list of {lo} to {hi} items, got {value!r}")
            return None
        bounds = {k: v for k, v in meta.items() if k in ("min", "max", "gt")}
        before = len(problems)
        items = [_check_value(v, inner, bounds, f"{where}[{i}]", problems) for i, v in enumerate(value)]
        return tuple(items) if len(problems) == before else None
    if origin is tuple:
        args = typing.get_args(t)
        n = meta.get("len", len(args))
        if not isinstance(value, list) or len(value) != n:
            problems.append(f"{where}: expected a list of {n} numbers, got {value!r}")
            return None
        before = len(problems)
        items = [_check_scalar(v, args[min(i, len(args) - 1)], meta, f"{where}[{i}]", problems) for i, v in enumerate(value)]
        return tuple(items) if len(problems) == before else None
    return _check_scalar(value, t, meta, where, problems)


def _build(cls, data: Mapping, prefix: str, problems: list[str]):
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    names = {f.name for f in fields}
    before = len(problems)
    for key in data:
        if key not in names:
            where = f"{prefix}.{key}" if prefix else key
            problems.append(f"{where}: unknown key; known keys here: {', '.join(sorted(names))}")
    kwargs = {}
    for f in fields:
        where = f"{prefix}.{f.name}" if prefix else f.name
        if f.name not in data:
            if f.default is dataclasses.MISSING:
                problems.append(f"{where}: missing (required)")
            continue
        kwargs[f.name] = _check_value(data[f.name], hints[f.name], dict(f.metadata), where, problems)
    return cls(**kwargs) if len(problems) == before else None


def _cross_checks(card: Card) -> list[str]:
    """Problems that involve more than one field."""
    out = []
    cam, ws = card.camera, card.workspace
    if not 0 <= cam.cx_px < cam.width_px or not 0 <= cam.cy_px < cam.height_px:
        out.append("camera.cx_px/cy_px: the principal point must lie inside the image")
    if cam.position_m[2] >= 0:
        out.append("camera.position_m[2]: the base camera must be under the plate (z < 0)")
    if cam.rotation_rpy_rad is not None and any(cam.rotation_rpy_rad):
        out.append("camera.rotation_rpy_rad: the base camera looks straight up, unturned; leave it out")
    for name in OTHER_CAMERAS.values():
        spec = getattr(card, name)
        if spec is None:
            continue
        from gripflow.datasets.camera import CameraModel

        model = CameraModel.from_spec(spec)
        if not 0 <= spec.cx_px < spec.width_px or not 0 <= spec.cy_px < spec.height_px:
            out.append(f"{name}.cx_px/cy_px: the principal point must lie inside the image")
        if spec.position_m[2] <= 0:
            out.append(f"{name}.position_m[2]: a camera over the plate must be above it (z > 0)")
        elif model.R[2, 2] >= 0:
            out.append(f"{name}.rotation_rpy_rad: the camera must look down at the plate (e.g. [3.1416, 0, 0])")
    for axis in ("x", "y"):
        lo, hi = getattr(ws, f"enclosure_{axis}_m")
        if hi - lo <= 2 * ws.margin_m:
            out.append(f"workspace.enclosure_{axis}_m: the enclosure must be wider than twice workspace.margin_m")
    t = TASKS.get(card.kind)
    missing = [name for name in t.sections if getattr(card, name) is None]
    for name in missing:
        out.append(f"{name}: missing (required when kind = {card.kind!r})")
    if not missing:
        out.extend(t.checks(card))
    ap = card.appearance
    for name in ("light", "noise_std"):
        lo, hi = getattr(ap, name)
        if lo > hi:
            out.append(f"appearance.{name}: low must not exceed high")
    if any(lo > hi for lo, hi in zip(ap.background_rgb_low, ap.background_rgb_high)):
        out.append("appearance.background_rgb_low: must not exceed background_rgb_high")
    return out
