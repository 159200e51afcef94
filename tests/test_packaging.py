"""setup.cfg ships every package of the source tree (an editable install hides a missing one)."""

import configparser
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_with_an_init_is_listed_in_setup_cfg():
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    listed = set(config["options"]["packages"].split())
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "sb3_boos").rglob("__init__.py")}
    assert on_disk - listed == set(), f"packages missing from setup.cfg: {sorted(on_disk - listed)}"
