"""What a recording looks like: the vehicle is drawn large enough to see at map scale (and says
so), and a headless screenshot carries no viewer chrome about the machine it ran on."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from quadsim.planning.trajectory import Hover
from quadsim.record.recording import DISPLAY_ENTITY, DISPLAY_SCALE, record_flight
from quadsim.sim import Simulator
from quadsim.world import world_from_dict

ROOM = {"bounds": {"extents": [-2, 2, -2, 2, 0, 3]}}


@pytest.fixture(scope="module")
def hovered():
    world = world_from_dict(ROOM, name="room")
    return world, Simulator(world).run(Hover((0.0, 0.0, 1.0), 0.2))


def _static_columns(path, entity: str) -> dict:
    columns = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path.lstrip("/") == entity and chunk.is_static:
            batch = chunk.to_record_batch()
            columns.update({f.name: batch.column(f.name).to_pylist() for f in batch.schema})
    return columns


def test_the_vehicle_is_also_drawn_enlarged_under_a_name_that_says_so(hovered, tmp_path):
    world, flight = hovered
    path = record_flight(tmp_path / "hover.rrd", world, flight)
    assert f"{DISPLAY_SCALE}x" in DISPLAY_ENTITY and DISPLAY_ENTITY.startswith("vehicle/")
    true_size, enlarged = _static_columns(path, "vehicle/body"), _static_columns(path, DISPLAY_ENTITY)
    assert enlarged.pop("Transform3D:scale") == [[[float(DISPLAY_SCALE)] * 3]]
    shapes = {k for k in true_size if ":" in k}
    assert shapes and {k for k in enlarged if ":" in k} == shapes  # the same geoms, scaled by the transform
    for k in shapes:
        assert enlarged[k] == true_size[k], k


def test_a_screenshot_has_no_warning_badges_in_its_top_band(hovered, tmp_path, run_cli):
    from test_recording import vulkan_driver

    reason = vulkan_driver()
    if reason:
        pytest.skip(f"headless rendering needs Vulkan: {reason}")
    from PIL import Image

    world, flight = hovered
    path = record_flight(tmp_path / "hover.rrd", world, flight)
    code, _, err = run_cli("replay", path, "--screenshot", tmp_path / "shot.png", "--size", "800x450")
    assert code == 0, err
    band = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB")).astype(int)[:30]
    # The viewer's top panel writes "Menu" and its orange "Software rasterizer" / "Docker" badges
    # here on a machine like CI's; with it left out the band is dark and empty.
    orange = (band[..., 0] > 180) & (band[..., 1] > 90) & (band[..., 1] < 190) & (band[..., 2] < 90)
    assert orange.sum() == 0 and (band.max(axis=-1) > 128).sum() == 0
