"""The building blocks of the profile schema: the section base, bounded field types, errors, shared limits.

The bottom layer: it imports nothing of the gateway, so a plugin (a detector, a source) can declare its
own config section here-from without importing `gateway.profile`, which assembles the whole schema from
the registered plugins.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

MAX_ZONES = 16  # zones per zone set: the telegram, the register map and the object dictionary have this many
MAX_POLYGON_POINTS = 256  # a zone drawn by hand has a handful; 15,000 points blocked the loop (issue 19)


class Section(BaseModel):
    """Base of every profile section: unknown keys are errors, values are checked on assignment."""

    # allow_inf_nan=False: .inf / .nan (YAML or --set) are refused in every float of every section
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, allow_inf_nan=False)


Port = Annotated[int, Field(ge=1, le=65535)]
Coordinate = Annotated[float, Field(ge=-100_000, le=100_000)]  # pixels (or 0..1 when normalized)
Point = tuple[Coordinate, Coordinate]


def check_polygons(v: list[list[Point]]) -> list[list[Point]]:
    """A list of polygons: each of 3 to MAX_POLYGON_POINTS points (a field validator's body)."""
    for i, poly in enumerate(v):
        if len(poly) < 3:
            raise ValueError(f"[{i}] needs at least 3 points")
        if len(poly) > MAX_POLYGON_POINTS:
            raise ValueError(f"[{i}] has {len(poly)} points; at most {MAX_POLYGON_POINTS}")
    return v


class ProfileError(ValueError):
    """A profile that cannot be used; the message names the key path and what is allowed."""

    def __init__(self, message: str, source: str = "") -> None:
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)


def key_path(loc: tuple[Any, ...]) -> str:
    """('zones', 1, 'polygon') -> 'zones[1].polygon'"""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif str(part).startswith(("function-", "tagged-union")):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out


# --- plugin sections ----------------------------------------------------------------------------------

class PluginConfig(Section):
    """Base of a plugin's own section (a detector's, a source's)."""

    # A plugin added after profiles' CRCs were published sets this: its section, while at its defaults, is
    # left out of the resolved configuration (so of the CRC), and every existing profile keeps its CRC.
    omit_at_default: ClassVar[bool] = False

    def check_selected(self) -> None:
        """Raise ValueError naming the key when this section cannot run as the selected `kind`."""


S = TypeVar("S", bound=Section)


class PluginSections(Section):
    """`kind` (which plugin runs) and one sub-section per registered plugin that has settings.

    The concrete classes (`gateway.profile.DetectorConfig`, `SourceConfig`) are assembled from a registry by
    `plugin_sections`; a type checker cannot know their sub-sections, so typed code asks for one with
    `section(Model)`.
    """

    kind: str = ""  # the assembled class: Literal[the registry's kinds], the first by default
    plugin_models: ClassVar[Mapping[str, type[PluginConfig] | None]] = {}

    if TYPE_CHECKING:  # the plugins' sub-sections exist at run time only (assembled from the registry)
        def __getattr__(self, name: str) -> Any: ...

    def section(self, model: type[S]) -> S:
        """The sub-section whose model is `model` (e.g. `config.section(MotionConfig)`)."""
        for kind, m in self.plugin_models.items():
            if m is model:
                value = getattr(self, kind)
                if isinstance(value, model):
                    return value
        raise LookupError(f"no section of type {model.__name__}; registered: {', '.join(self.plugin_models)}")

    def selected(self) -> PluginConfig | None:
        """The sub-section of the selected `kind` (None when that plugin has no settings)."""
        if self.plugin_models.get(self.kind) is None:
            return None
        value = getattr(self, self.kind)
        return value if isinstance(value, PluginConfig) else None

    @model_validator(mode="after")
    def _selected_can_run(self) -> PluginSections:
        section = self.selected()
        if section is not None:
            try:
                section.check_selected()
            except ValueError as err:
                raise ValueError(f"{self.kind}.{err}") from None
        return self


def _at_default(section: Any) -> bool:
    return bool(section == type(section)())


def plugin_sections(name: str, doc: str, models: Mapping[str, type[PluginConfig] | None],
                    module: str) -> type[PluginSections]:
    """The section class `name`: `kind` (the first plugin is the default) and one sub-section per model."""
    kinds = tuple(models)
    if not kinds:
        raise ValueError(f"{name}: no plugin is registered")
    kind_type: Any = Literal.__getitem__(kinds)
    fields: dict[str, Any] = {"kind": (kind_type, kinds[0])}
    for kind, model in models.items():
        if model is not None and model.omit_at_default:
            fields[kind] = (model, Field(default_factory=model, exclude_if=_at_default))
        elif model is not None:
            fields[kind] = (model, Field(default_factory=model))
    cls = create_model(name, __base__=PluginSections, __module__=module, __doc__=doc, **fields)
    cls.plugin_models = dict(models)
    return cls
