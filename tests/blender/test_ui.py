"""What the panel and menus name exists in both Blenders (their draw code needs a window to run)."""

import re
from pathlib import Path

import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.session import catalog  # noqa: E402

from ..conftest import REPO  # noqa: E402

BLENDER = REPO / "zzavatar_addon" / "blender"


def _sources():
    return {p.name: p.read_text() for p in BLENDER.glob("*.py")}


def test_every_icon_exists():
    icons = set(bpy.types.UILayout.bl_rna.functions["prop"].parameters["icon"].enum_items.keys())
    used = {i for text in _sources().values() for i in re.findall(r'icon="([A-Z0-9_]+)"', text)}
    assert used and used <= icons, sorted(used - icons)


def test_every_operator_the_ui_calls_is_registered():
    called = {i for text in _sources().values()
              for i in re.findall(r'operator\("zzavatar\.([a-z_]+)"', text)}
    called |= {i for text in _sources().values() for i in re.findall(r'bpy\.ops\.zzavatar\.([a-z_]+)\(', text)}
    missing = [name for name in sorted(called) if not hasattr(bpy.types, f"ZZAVATAR_OT_{name}")]
    assert called and not missing, missing


def test_every_property_the_panel_draws_exists():
    text = (BLENDER / "panel.py").read_text()
    scene_props = set(bpy.types.Scene.bl_rna.properties["zzavatar"].fixed_type.properties.keys())
    object_props = set(bpy.types.Object.bl_rna.properties["zzavatar"].fixed_type.properties.keys())
    drawn = set(re.findall(r'prop\((?:settings|s), "([a-z_]+)"', text))
    drawn |= {param.name for f in catalog.FILTERS for param in f.params}   # drawn for the chosen filter
    assert drawn and drawn <= scene_props | object_props, sorted(drawn - scene_props - object_props)


def test_panels_sit_in_the_zzavatar_sidebar_tab():
    panels = [getattr(bpy.types, n) for n in dir(bpy.types) if n.startswith("ZZAVATAR_PT_")]
    assert len(panels) == 4      # main, avatars, takes, prepare avatar
    assert all(p.bl_space_type == "VIEW_3D" and p.bl_region_type == "UI" and p.bl_category == "ZZavatar"
               for p in panels)


def test_import_and_export_menus_offer_the_operators():
    def entries(menu):
        return [f.__name__ for f in getattr(menu.draw, "_draw_funcs", [])]
    assert "menu_import" in entries(bpy.types.TOPBAR_MT_file_import)
    assert "menu_export" in entries(bpy.types.TOPBAR_MT_file_export)
