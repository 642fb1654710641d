"""A run's settings as its manifest records them, and how they compare with the settings asked for."""

from __future__ import annotations

import dataclasses
import json


def plain(config) -> dict:
    """A config dataclass as the manifest stores it (tuples as lists), for comparing with a manifest's."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def same_settings(made: dict, config) -> bool:
    """Whether a manifest's config `made` is `config`: rebuilt as `config`'s dataclass, so that a field added to
    the config since the run was made, absent from its manifest, counts as what the run used (its default, or
    the dataclass's `UNRECORDED` value)."""
    return not settings_differences(made, config)


def settings_differences(made: dict, config) -> list[str]:
    """Each setting in which a manifest's config `made` differs from `config`, as "<field> <made> made, <asked>
    asked" (rebuilt as `same_settings` does); empty where they are the same."""
    made_config = rebuilt(type(config), made)
    if made_config is None:
        return [f"settings that are not {type(config).__name__}'s"]
    was, asked = plain(made_config), plain(config)
    return [f"{field} {was[field]!r} made, {asked[field]!r} asked" for field in asked if was[field] != asked[field]]


def rebuilt(config_class, made: dict):
    """`config_class(**made)`, a field absent from `made` at its `UNRECORDED` value where the class names one, or
    None where the manifest's settings are not of this dataclass (a field that it no longer has, a value that it
    refuses)."""
    try:
        return config_class(**{**getattr(config_class, "UNRECORDED", {}), **made})
    except (TypeError, ValueError):
        return None
