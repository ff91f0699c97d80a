"""Render docs/episode_e8.png: configuration E at 8 deg, 6 s into the episode (MuJoCo, EGL).

    MUJOCO_GL=egl .venv/bin/python docs/render.py
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from compliant_cell.control.presets import CONFIGS, arm_params  # noqa: E402
from compliant_cell.services.fused import FusedCell  # noqa: E402
from compliant_cell.sim_cell.initial import MOUTH  # noqa: E402
from compliant_cell.sim_cell.scene import SceneOptions  # noqa: E402
from compliant_cell.sim_cell.service import SimConfig  # noqa: E402


def write_png(path: Path, rgb) -> None:
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[i].tobytes() for i in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(tag + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", crc)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2,
                                                                      0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def main() -> None:
    fused = FusedCell(SimConfig(wait_for_controllers_s=0.5,
                                scene=SceneOptions(link_meshes=True)),  # the arms drawn
                      controller="impedance")
    client = fused.client()
    fused.serve_in_thread()
    client.run_episode(6000, 8.0, 0, params={a: arm_params(CONFIGS["E"], a)
                                              for a in ("master", "slave")})
    cell = fused.sim.cell
    cell.model.vis.global_.offwidth, cell.model.vis.global_.offheight = 960, 540
    renderer = mujoco.Renderer(cell.model, 540, 960)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = MOUTH  # from in front of the two arms, which face +x
    cam.distance, cam.azimuth, cam.elevation = 1.5, 200, -25
    renderer.update_scene(cell.data, camera=cam)
    write_png(Path(__file__).with_name("episode_e8.png"), renderer.render())
    fused.close()


if __name__ == "__main__":
    main()
