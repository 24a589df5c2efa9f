"""The strategy registry: lazy built-ins, decorator registration, plugins, clear errors."""

from importlib.metadata import EntryPoint

import pytest

from corridor_env import registry as registry_module
from corridor_env.config import build, require_positive
from corridor_env.registry import Registry, load_object


class Dummy:
    def __init__(self, **params):
        self.params = params


def test_builtin_is_loaded_lazily_and_made_with_params():
    reg = Registry("thing", "corridor_env.test_things", {"dummy": f"{__name__}:Dummy"})
    assert reg.available() == ["dummy"]
    obj = reg.make("dummy", a=1)
    assert isinstance(obj, Dummy) and obj.params == {"a": 1}


def test_unknown_name_lists_the_choices():
    reg = Registry("thing", "corridor_env.test_things", {"dummy": f"{__name__}:Dummy"})
    with pytest.raises(ValueError, match="unknown thing 'nope'; available: dummy"):
        reg.get("nope")


def test_register_decorator_and_conflicts():
    reg = Registry("thing", "corridor_env.test_things", {})

    @reg.register("mine")
    class Mine:
        pass

    assert reg.get("mine") is Mine
    reg.register("mine", Mine)  # same class again is fine
    with pytest.raises(ValueError, match="already registered"):
        reg.register("mine", Dummy)
    with pytest.raises(ValueError, match="identifier"):
        reg.register("not a name", Dummy)


def test_entry_point_plugins_are_found(monkeypatch):
    ep = EntryPoint(name="plugged", value=f"{__name__}:Dummy", group="corridor_env.test_things")
    monkeypatch.setattr(registry_module, "entry_points", lambda group: [ep] if group == ep.group else [])
    reg = Registry("thing", "corridor_env.test_things", {})
    assert reg.available() == ["plugged"]
    assert isinstance(reg.make("plugged"), Dummy)


def test_load_object_needs_colon():
    with pytest.raises(ValueError, match="module:Attribute"):
        load_object("corridor_env.registry")


def test_build_names_unknown_fields_and_validates():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Params:
        speed: float = 1.0

        def __post_init__(self):
            require_positive(self, "speed")

    assert build(Params, {"speed": 2.0}).speed == 2.0
    assert build(Params, Params(3.0)).speed == 3.0
    with pytest.raises(ValueError, match="no field.*sped.*valid: speed"):
        build(Params, sped=1.0)
    with pytest.raises(ValueError, match=r"Params.speed must be > 0"):
        build(Params, speed=-1.0)
    with pytest.raises(ValueError, match="must be a number"):
        build(Params, speed="fast")
