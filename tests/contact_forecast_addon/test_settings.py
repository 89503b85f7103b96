"""The forecast settings are declared once (contact_forecast_addon/settings.py): the API's dataclass, the
batch command's options, the Forecast operator and the Forecast panel are all made from that table."""
from __future__ import annotations

import argparse
import dataclasses

import pytest

from addon_source import addon_module

settings = addon_module("settings")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(exit_on_error=False)
    settings.add_arguments(p)
    return p


def test_the_dataclass_has_one_field_per_setting_with_its_default():
    fields = {f.name: f.default for f in dataclasses.fields(settings.ForecastSettings)}
    assert fields == {s.name: s.default for s in settings.SETTINGS}
    assert settings.ForecastSettings(frames=30).to_dict()["frames"] == 30


def test_zero_means_the_weights_own_value_for_distance_and_frames():
    assert settings.BY_NAME["contact_distance"].default == 0.0
    assert settings.BY_NAME["frames"].default == 0


def test_the_batch_options_give_only_what_was_given():
    opts = parser().parse_args(["--forecast-frames", "30", "--no-contact-empties", "--device", "CPU",
                                "--joint-map", "mixamo", "--contact-distance", "0.25"])
    assert settings.from_arguments(opts) == {"frames": 30, "contact_empties": False, "device": "cpu",
                                             "joint_map": "mixamo", "contact_distance": 0.25}
    assert settings.from_arguments(parser().parse_args([])) == {}
    assert settings.from_arguments(parser().parse_args(["--contact-cleanup"])) == {"contact_cleanup": True}


@pytest.mark.parametrize("args", [["--forecast-frames", "-1"], ["--contact-distance", "5"], ["--device", "tpu"],
                                  ["--blend-frames", "x"]])
def test_the_batch_options_refuse_values_outside_the_tables_range(args):
    with pytest.raises(argparse.ArgumentError):
        parser().parse_args(args)


def test_the_operator_and_the_panel_have_the_tables_properties_and_defaults(blender):
    bpy = blender.bpy
    table = blender.submodule("contact_forecast_addon.settings")
    operator = bpy.ops.contact_forecast.forecast.get_rna_type().properties
    panel = bpy.context.scene.contact_forecast.bl_rna.properties
    for s in table.SETTINGS:
        assert operator[s.name].default == pytest.approx(s.default), s.name
        assert operator[s.name].description == s.help
        if s.panel and not s.ui:
            assert panel[s.name].default == pytest.approx(s.default), s.name
        assert s.name in panel or not s.panel
    assert "seed" not in panel and "device" not in panel
    assert panel["include_collection"].fixed_type.identifier == "Collection"
    assert panel["preview_joint"].enum_items[0].identifier == "MAX"
